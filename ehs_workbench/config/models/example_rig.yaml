# The example rig's model as ehs_identify found it (docs/identification.md §6): the 30 s
# identify_deviated experiment recorded offline and identified, reproduced by
#   python -m ehs_workbench.bag.offline --scenario identify_deviated --controller proposed \
#       --bag-dir bags --name rig
#   ehs_identify bags/rig --out example_rig.yaml
# The rig's truth is identify_deviated's true_model (J 0.25, B 100, Af 12, beta_e 4.2e8,
# kt 1.3e-8, Ct 2e-12, null 0.15 V). The spool's lag was not resolved (none fitted).
# Loads as a model_file, a scenario's nominal_model: and --model.
model:
  J: 0.25010987708951266
  B: 100.00186130759631
  Dm: 5.8e-05
  beta_e: 420177968.10659486
  kt: 1.3001310855116952e-08
  Ct: 2.003432865351987e-12
  Ps: 10000000.0
  Af: 11.996736630557773
  Vt: 0.000116
  friction_gain: 100.0
  sqrt_floor: 1000.0
valve:
  null_offset: 0.1499982786308894
