# Case 2 of the paper with the funnel restart policy (docs/robustness.md): the scenario of
# paper_robustness_restart.yaml.
scenario:
  name: case2_funnel_restart
  description: case 2 with funnel_policy restart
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
  controller: {funnel_policy: restart}
  metrics:
    windows: [[1.0, 10.0]]
