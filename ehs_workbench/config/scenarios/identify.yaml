# The identification experiment (docs/identification.md): the proposed controller tracks a
# slow logarithmic chirp (large strokes at speeds from ~0.01 to ~2.5 rad/s, many reversals)
# plus a small fast multisine (0.5-20 Hz), so that ehs_identify can tell inertia, viscous and
# Coulomb friction, bulk modulus, flow gain, leakage and the valve's null apart.
# On Table 1's rig the travel stays within +-0.36 rad, the speed below 3 rad/s and the valve
# input below 6 V (limited to 10 V); the disturbances are off. Scale `amplitude`s, `travel`
# and `valve_limit` to another rig (docs/identification.md section 1).
scenario:
  name: identify
  description: identification experiment, log chirp 0.02-1.2 Hz + multisine 0.5-20 Hz, 30 s
  duration: 30.0
  period: 1.0e-3
  reference:
    type: sum
    travel: [-0.5, 0.5]
    terms:
      - {type: chirp, amplitude: 0.35, f_start: 0.02, f_end: 1.2, sweep: logarithmic,
         start: 0.5, duration: 29.0, fade: 1.0}
      - {type: multisine, amplitude: 0.005, f_min: 0.5, f_max: 20.0, period: 2.0,
         start: 0.5, duration: 29.0, fade: 1.0}
  disturbance: {enabled: false}
  plant: {substeps: 20, valve_limit: 10.0, encoder_resolution: 1.5e-4, pressure_noise_std: 2.0e+4}
  planner: {law: sat, a_max: 200.0, a_min: -200.0}
  metrics:
    windows: [[1.0, 30.0]]
