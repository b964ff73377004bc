# The identification experiment (identify.yaml) on an example deviated rig: inertia +25 %,
# viscous friction +11 %, Coulomb friction +20 %, bulk modulus -40 %, flow gain +8.6 %,
# leakage x2, valve null offset 0.15 V (docs/identification.md section 6). Its true_model is
# what ehs_identify should find; the tests and bench/bench_identify.py use it.
scenario:
  name: identify_deviated
  description: the identify experiment on an example deviated rig (docs/identification.md)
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
  true_model:
    J: 0.25
    B: 100.0
    Af: 12.0
    beta_e: 4.2e+8
    kt: 1.3e-8
    Ct: 2.0e-12
    valve_null_offset: 0.15
