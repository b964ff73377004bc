# The proposed controller tuned for the example rig, on the model ehs_identify found for it
# (case2_identified: the cores and the simulated plant on ../models/example_rig.yaml). The
# identification's own 95 % intervals are a few 0.1 % wide; the draws spread +-10 % on J, B,
# beta_e, kt, Af and Ct about the identified values instead, for what changes between the
# commissioning run and service (oil temperature moves beta_e and the leakage, seals the
# friction). The peak error Me is minimised (its 95th percentile over 32 draws), the valve
# input stays within 10 V, 1000 other draws verify the gains, and case2_deviated (the rig's
# truth, never a tuning draw) checks them:
#   ehs_tune retune_identified --out results/retune_identified
#   ehs_offline --scenario case2_deviated --controller proposed \
#       --model ehs_workbench/config/models/example_rig.yaml \
#       --overrides results/retune_identified/gains.yaml
tune:
  name: retune_identified
  description: proposed controller on the example rig's identified model, Me over +-10 % draws
  scenario: case2_identified
  controller: proposed
  draws:
    sampling: {method: lhs, samples: 32, seed: 2027}
    outcome: {divergence_bound: 0.5}
    factors:
      J: {dist: uniform, percent: 10}
      B: {dist: uniform, percent: 10}
      beta_e: {dist: uniform, percent: 10}
      kt: {dist: uniform, percent: 10}
      Af: {dist: uniform, percent: 10}
      Ct: {dist: uniform, percent: 10}
  held_out: {samples: 1000, seed: 8}
  objective: {metric: Me, quantile: 0.95}
  constraints: {peak_u: 10.0}
  optimiser: {method: cma, budget: 400, seed: 1}   # CMA-ES: docs/tuning.md §5 compares it with de
  parameters:
    controller.k1: {low: 50.0, high: 2000.0, scale: log}
    controller.k2: {low: 50.0, high: 2000.0, scale: log}
    controller.k3: {low: 30.0, high: 1500.0, scale: log}
    controller.Tf: {low: 5.0e-4, high: 5.0e-3, scale: log}
    observers.omega1: {low: 150.0, high: 1500.0, scale: log}
    observers.omega2: {low: 150.0, high: 1500.0, scale: log}
