# Case 1 of the paper (section 4): a π/8 rad step at t = 5 s under the eq-60 disturbances.
scenario:
  name: case1
  description: pi/8 rad step at 5 s, d1 = 500 sin(pi t/2), d2 = 5e5 sin(pi t/2)
  duration: 10.0
  period: 1.0e-3
  reference: {type: step, time: 5.0, amplitude: 0.39269908169872414}
  disturbance:
    enabled: true
    d1_amplitude: 500.0
    d1_frequency: 1.5707963267948966
    d2_amplitude: 5.0e+5
    d2_frequency: 1.5707963267948966
  plant: {substeps: 20}          # valve_limit: .inf (off), as the paper runs its baselines
  metrics:
    windows: [[1.0, 3.0], [7.0, 9.0]]   # steady-state windows (Fig. 5 zooms; docs/spec.md §5)
