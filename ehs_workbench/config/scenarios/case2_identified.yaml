# Case 2 on the example rig as ehs_identify found it: the cores on the identified model
# (../models/example_rig.yaml) and a simulated plant that is that model (its values to four
# digits). ehs_tune retune_identified tunes the proposed controller over draws around it;
# case2_deviated (the rig's truth) verifies the gains on a plant the tuning never saw.
scenario:
  name: case2_identified
  description: case 2 on the example rig's identified model (cores and plant)
  duration: 10.0
  period: 1.0e-3
  reference: {type: sine, amplitude: 0.7853981633974483, frequency: 1.5707963267948966}
  disturbance:
    enabled: true
    d1_amplitude: 500.0
    d1_frequency: 1.5707963267948966
    d2_amplitude: 5.0e+5
    d2_frequency: 1.5707963267948966
  plant: {substeps: 20}
  metrics:
    windows: [[1.0, 10.0]]
  nominal_model: ../models/example_rig.yaml
  true_model:
    J: 0.2501
    B: 100.0
    Af: 12.0
    beta_e: 4.202e+8
    kt: 1.300e-8
    Ct: 2.003e-12
    valve_null_offset: 0.15
