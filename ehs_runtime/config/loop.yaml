# The control loop every ehs_ppc node shares: each node's `period` parameter defaults to it
# (ehs_runtime.config.default_period), the offline loop and the scenarios too.
loop:
  period: 0.001           # control period T [s]
