# Nominal model of the hydraulic rotary actuator: Table 1 of the paper, SI units.
# This file is the single source of the nominal model; estimator, controller and the
# simulated plant all load it (the plant's true parameters are these plus `true_*` overrides).
model:
  J: 0.2            # load inertia [kg m^2]
  B: 90.0           # viscous friction [N m s/rad]
  Dm: 5.8e-5        # radian displacement [m^3/rad]
  beta_e: 7.0e+8    # effective bulk modulus [Pa]
  kt: 1.1969e-8     # total flow gain [m^3/(s V Pa^0.5)] (already holds 1/sqrt(rho))
  Ct: 1.0e-12       # internal leakage [m^3/(s Pa)]
  Ps: 1.0e+7        # supply pressure [Pa]
  Af: 10.0          # Coulomb friction magnitude [N m]
  Vt: 1.16e-4       # total control volume [m^3]
  friction_gain: 100.0     # S_f(x2) = tanh(friction_gain * x2) [s/rad] (not given in the paper)
  sqrt_floor: 1.0e+3       # floor of Ps - sgn(u) P_L under the square root [Pa]
