# Beyond the paper (docs/robustness.md): large setpoint jumps 0 -> 1 -> -0.5 -> 0.2 rad under the
# eq-60 disturbances, with planner bounds the plant can follow (bounds: capability, i.e.
# ehs_planner.capability with the installed options: margin 0.8, d1_peak 500 rad/s^2,
# a_limit 40 rad/s^2 -> +-4.18 rad/s, +-40 rad/s^2) and the paper's fixed funnel.
scenario:
  name: setpoints_capability
  description: setpoints 0 -> 1 (1 s) -> -0.5 (4 s) -> 0.2 rad (7 s), capability bounds, fixed funnel
  duration: 10.0
  period: 1.0e-3
  reference:
    type: sequence
    setpoints: [[1.0, 1.0], [4.0, -0.5], [7.0, 0.2]]
  disturbance:
    enabled: true
    d1_amplitude: 500.0
    d1_frequency: 1.5707963267948966
    d2_amplitude: 5.0e+5
    d2_frequency: 1.5707963267948966
  plant: {substeps: 20}
  planner: {bounds: capability}
  metrics:
    windows: [[0.5, 1.0], [2.0, 4.0], [5.0, 7.0], [8.0, 10.0]]   # settled on each setpoint
