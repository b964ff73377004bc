# The proposed controller retuned for T = 2 ms (500 Hz): case 2's reference and disturbances at
# twice the paper's period, where the paper's gains diverge. The gains must hold (no divergence,
# no funnel violation: the paper's funnel stays the specification; |u| within 10 V) on every one
# of 32 plants with the paper's robustness spread (J, B, beta_e, kt, Af each +-20 %), and the 95th
# percentile of mu over them is minimised; 1000 other plants of the same spread verify them.
#   ehs_tune retune_2ms --out results/retune_2ms
#   ehs_offline --scenario case2_2ms --controller proposed --overrides results/retune_2ms/gains.yaml
tune:
  name: retune_2ms
  description: proposed controller, case 2 at T = 2 ms, robust over +-20 % on J, B, beta_e, kt, Af
  scenario: case2_2ms
  controller: proposed
  draws:
    sampling: {method: lhs, samples: 32, seed: 2026}
    outcome: {divergence_bound: 0.5}
    factors:
      J: {dist: uniform, percent: 20}
      B: {dist: uniform, percent: 20}
      beta_e: {dist: uniform, percent: 20}
      kt: {dist: uniform, percent: 20}
      Af: {dist: uniform, percent: 20}
  held_out: {samples: 1000, seed: 7}
  objective: {metric: mu, quantile: 0.95}
  constraints: {peak_u: 10.0}    # [V]: a servo valve's input range (the paper's runs stay near 4 V)
  optimiser: {method: cma, budget: 400, seed: 1}   # CMA-ES: docs/tuning.md §5 compares it with de
  parameters:
    controller.k1: {low: 30.0, high: 3000.0, scale: log}
    controller.k2: {low: 30.0, high: 3000.0, scale: log}
    controller.k3: {low: 15.0, high: 1500.0, scale: log}
    controller.Tf: {low: 5.0e-4, high: 1.0e-2, scale: log}
    observers.omega1: {low: 100.0, high: 1500.0, scale: log}
    observers.omega2: {low: 100.0, high: 1500.0, scale: log}
