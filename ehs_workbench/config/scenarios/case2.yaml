# Case 2 of the paper (section 4): x_r = (pi/4) sin(pi t/2) under the eq-60 disturbances.
scenario:
  name: case2
  description: (pi/4) sin(pi t/2), d1 = 500 sin(pi t/2), d2 = 5e5 sin(pi t/2)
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
