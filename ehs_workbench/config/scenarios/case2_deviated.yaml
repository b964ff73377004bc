# Case 2 of the paper on the example deviated rig of identify_deviated.yaml (its true_model):
# the run docs/identification.md section 6 compares with the nominal and the identified model
# (ehs_offline --scenario case2_deviated [--model MODEL.yaml]).
scenario:
  name: case2_deviated
  description: case 2 on the example deviated rig of identify_deviated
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
  true_model:
    J: 0.25
    B: 100.0
    Af: 12.0
    beta_e: 4.2e+8
    kt: 1.3e-8
    Ct: 2.0e-12
    valve_null_offset: 0.15
