# Beyond the paper (docs/robustness.md): the setpoint jumps of setpoints_capability.yaml with a
# saturating valve (plant valve_limit 10 V, controller u_limit 10 V) and capability bounds for
# that valve (u_max 10 V: +-2.70 rad/s against d1_peak 500, a_limit 40 rad/s^2), fixed funnel.
scenario:
  name: setpoints_valve10
  description: setpoints 0 -> 1 -> -0.5 -> 0.2 rad, valve and command limited to 10 V, capability bounds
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
  plant: {substeps: 20, valve_limit: 10.0}
  planner:
    bounds: capability
    capability: {u_max: 10.0}   # merged key by key with the installed capability options
  controller: {u_limit: 10.0}
  metrics:
    windows: [[0.5, 1.0], [2.0, 4.0], [5.0, 7.0], [8.0, 10.0]]
