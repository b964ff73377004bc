# Command-filtered backstepping controller (paper section 3.3, eqs 34-58; docs/spec.md §4).
# `common` holds the paper's values; each variant section overrides it. Floats are written
# with a dot and a signed exponent (PyYAML reads 1e-3 as a string).
controller:
  common:
    k1: 3.5e+2              # gain of eq 45 [1/s]
    k2: 2.5e+2              # gain of eq 51 [1/s]
    k3: 1.5e+2              # gain of eq 58 [1/s]
    Tf: 1.0e-3              # command filter time constant [s]
    rho0: 7.853981633974483e-1   # rho(0) = pi/4 [rad] (eq 34)
    rho_inf: 2.0e-3         # rho(inf) [rad] (eq 34)
    phi: 1.0e+1             # funnel convergence rate [1/s] (eq 34)
    v_lower: 1.0            # -v_lower*rho < e1 (eq 36)
    v_upper: 1.0            # e1 < v_upper*rho (eq 36)
    lambda_margin: 1.0e-3   # lambda saturated this fraction of the funnel width inside it
    u_limit: .inf           # output clip [V]; .inf = none (the paper's lockstep scenarios)
    funnel_policy: fixed    # fixed (paper) | restart (rho restarts on funnel exit / new setpoint)
    restart_fill: 5.0e-1    # funnel fraction the error fills after a restart (restart only)
    restart_threshold: 9.0e-1  # restart once |lambda| passes this funnel fraction (restart only)
  proposed:                 # PPC CF-BSC with ESMO + LESO, tracks the planner output
    ppc: true
  deso_bc:                  # CF-BSC baseline with DESO + LESO, tracks the raw reference
    ppc: false
  seso_bc:                  # CF-BSC baseline with one fourth-order ESO, tracks the raw reference
    ppc: false
