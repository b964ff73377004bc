# Observer parameters (paper section 3.1, docs/spec.md §2), SI units. Loaded by
# ehs_observers.params.load_observer_params(); absent keys take the same defaults.
# Exponents carry a sign: PyYAML reads 7.0e8 as a string, 7.0e+8 as a float.
observers:
  omega1: 4.5e+2       # ESMO bandwidth omega1 [rad/s] (eq 12)
  ell1: 1.0e+1         # ESMO sliding gain ell1 [rad/s] (not in the paper; docs/spec.md §2)
  delta: 1.0e-3        # tanh boundary layer delta [rad] (Remark 1; not in the paper)
  omega2: 4.5e+2       # LESO bandwidth omega2 [rad/s] (eq 24)
  omega_deso: 4.5e+2   # DESO-BC mechanical third-order ESO bandwidth [rad/s]
  omega_seso: 4.5e+2   # SESO-BC fourth-order ESO bandwidth [rad/s]
  substeps: 5          # RK4 sub-steps per sample interval (200 us at 1 kHz; see params.py)
  interpolate: true    # x1, x3 linearly interpolated inside the interval (false: y_(k-1) held)
