# Beyond the paper (docs/robustness.md): the 3 rad step of step3_paper_restart.yaml (paper planner
# bounds, infeasible) with a saturating valve: plant valve_limit 10 V, controller u_limit 10 V,
# funnel_policy restart.
scenario:
  name: step3_valve10_restart
  description: 3 rad step at 1 s, paper planner bounds, valve and command limited to 10 V, funnel restart
  duration: 6.0
  period: 1.0e-3
  reference: {type: step, time: 1.0, amplitude: 3.0}
  disturbance:
    enabled: true
    d1_amplitude: 500.0
    d1_frequency: 1.5707963267948966
    d2_amplitude: 5.0e+5
    d2_frequency: 1.5707963267948966
  plant: {substeps: 20, valve_limit: 10.0}
  controller: {funnel_policy: restart, u_limit: 10.0}
  metrics:
    windows: [[4.0, 6.0]]
