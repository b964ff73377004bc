# Case 2 of the paper (case2.yaml) with the original minimum-time planner law `sat` instead of the
# paper's `tanh` (eq 32, C = 1e5), which is effectively bang-bang and chatters on the sine
# (docs/spec.md §3.4). Everything else as case 2; docs/results.md compares the two.
scenario:
  name: case2_sat
  description: (pi/4) sin(pi t/2), d1 = 500 sin(pi t/2), d2 = 5e5 sin(pi t/2), planner law sat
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
  planner: {law: sat}
  metrics:
    windows: [[1.0, 10.0]]
