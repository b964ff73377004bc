# Beyond the paper (docs/robustness.md): a faster, smaller sine, x_r = 0.3 sin(4 t)
# (peak 1.2 rad/s, 4.8 rad/s^2), under the eq-60 disturbances, capability bounds, fixed funnel.
scenario:
  name: sine_fast
  description: 0.3 sin(4 t), capability bounds, paper funnel (fixed)
  duration: 10.0
  period: 1.0e-3
  reference: {type: sine, amplitude: 0.3, frequency: 4.0}
  disturbance:
    enabled: true
    d1_amplitude: 500.0
    d1_frequency: 1.5707963267948966
    d2_amplitude: 5.0e+5
    d2_frequency: 1.5707963267948966
  plant: {substeps: 20}
  planner: {bounds: capability}
  metrics:
    windows: [[1.0, 10.0]]
