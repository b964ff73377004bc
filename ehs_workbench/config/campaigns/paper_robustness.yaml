# The paper's robustness claim under modelling uncertainty: case 2 (sine reference under the
# eq-60 disturbances), the true plant's J, B, beta_e, kt and Af each drawn uniformly within
# ±20 % of the nominal model (the controllers keep the nominal model), 200 Latin-hypercube
# draws, all three controllers on every draw (paired comparison).
#   ehs_campaign run ehs_workbench/config/campaigns/paper_robustness.yaml --out results/paper_robustness
#   ehs_campaign report results/paper_robustness --plots results/paper_robustness/figures
campaign:
  name: paper_robustness
  description: case 2, ±20 % uniform on J, B, beta_e, kt, Af (true plant), 200 LHS draws
  scenario: case2
  controllers: [proposed, deso_bc, seso_bc]
  sampling: {method: lhs, samples: 200, seed: 2026}
  outcome: {divergence_bound: 0.5}     # [rad]: |eps1| above it (or non-finite) = diverged
  factors:
    J: {dist: uniform, percent: 20}
    B: {dist: uniform, percent: 20}
    beta_e: {dist: uniform, percent: 20}
    kt: {dist: uniform, percent: 20}
    Af: {dist: uniform, percent: 20}
