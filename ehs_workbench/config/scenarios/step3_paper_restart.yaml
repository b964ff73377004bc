# Beyond the paper (docs/robustness.md): a 3 rad step with the paper's planner bounds
# (+-30 rad/s, +-40 rad/s^2: the planner cruises at up to 11 rad/s, about twice the plant's top
# speed, docs/spec.md §1.9), unsaturated valve as in the paper, funnel_policy restart.
scenario:
  name: step3_paper_restart
  description: 3 rad step at 1 s, paper planner bounds, unsaturated valve, funnel restart
  duration: 6.0
  period: 1.0e-3
  reference: {type: step, time: 1.0, amplitude: 3.0}
  disturbance:
    enabled: true
    d1_amplitude: 500.0
    d1_frequency: 1.5707963267948966
    d2_amplitude: 5.0e+5
    d2_frequency: 1.5707963267948966
  plant: {substeps: 20}
  controller: {funnel_policy: restart}
  metrics:
    windows: [[4.0, 6.0]]   # the planner is at rest on 3 rad from about 1.55 s
