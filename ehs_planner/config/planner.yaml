# Trajectory planner (paper section 3.2, eqs 31-33; docs/spec.md §3) with the paper's values (section 4).
# Read by ehs_planner.config.load_planner_params(); keys are the fields of PlannerParams.
# Write floats with a dot and a signed exponent (1.0e+5): PyYAML reads 1e5 as a string.
planner:
  period: 1.0e-3       # sample period T of eq 31 [s]
  law: tanh            # eq 32 as published; 'sat' is the original minimum-time filter
  tanh_gain: 1.0e+5    # C_tp of eq 32 [-] (law tanh only)
  clamp_reference_velocity: true  # clip the reference velocity into [v_min, v_max] (beyond docs/spec.md §3)
  # bounds: explicit takes the four values below (the paper's, 5x what the plant can do,
  # docs/spec.md §1). bounds: capability derives them from the nominal model instead
  # (ehs_planner.capability, eq C5); then delete the four lines below.
  bounds: explicit
  v_max: 30.0          # v+ [rad/s]
  v_min: -30.0         # v- [rad/s]
  a_max: 40.0          # a+ [rad/s^2]
  a_min: -40.0         # a- [rad/s^2]
  capability:          # used by bounds: capability only
    margin: 0.8        # fraction of the top speed and of the acceleration left there
    d1_peak: 500.0     # disturbance peak to reserve [rad/s^2] (eq 60)
    u_max: null        # valve saturation [V]; null = unsaturated, as in the paper
    a_limit: 4.0e+1    # cap of the derived a_max [rad/s^2]: what the loop tracks inside rho_inf
