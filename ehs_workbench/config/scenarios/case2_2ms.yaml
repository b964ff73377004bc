# Case 2 of the paper (section 4) at T = 2 ms (500 Hz) instead of 1 ms: the paper's gains diverge
# here (the proposed controller's command grows without bound); ehs_tune retune_2ms finds gains
# that hold.
scenario:
  name: case2_2ms
  description: case 2 at T = 2 ms (500 Hz)
  duration: 10.0
  period: 2.0e-3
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
