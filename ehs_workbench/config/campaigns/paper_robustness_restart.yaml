# The proposed controller on the draws of paper_robustness.yaml (same factors, seed and
# count: the same 200 plants), with funnel_policy restart instead of the paper's fixed
# funnel (docs/robustness.md).
campaign:
  name: paper_robustness_restart
  description: proposed, funnel_policy restart, on the 200 draws of paper_robustness
  scenario: case2_funnel_restart.yaml
  controllers: [proposed]
  sampling: {method: lhs, samples: 200, seed: 2026}
  outcome: {divergence_bound: 0.5}
  factors:
    J: {dist: uniform, percent: 20}
    B: {dist: uniform, percent: 20}
    beta_e: {dist: uniform, percent: 20}
    kt: {dist: uniform, percent: 20}
    Af: {dist: uniform, percent: 20}
