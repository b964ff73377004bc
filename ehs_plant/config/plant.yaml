# Defaults of the plant node (ehs_plant/plant_node.py): each key is a ROS parameter of the node
# `plant` (section `disturbance` as `disturbance.<key>`), overridable with
# `--ros-args -p name:=value` or a `--params-file`. The period is the shared loop period
# (ehs_runtime/config/loop.yaml). The nominal model is not here: it lives once in
# ehs_runtime/config/model.yaml; the true plant is that model plus the `true_<p>` overrides (0 = nominal).
node:
  mode: lockstep          # lockstep (the plant is the time master) | realtime (steady clock)
  duration: 0.0           # [s]; 0 = run until stopped; lockstep: exit 0 after the last sample
  autostart: false        # lockstep: start without sim/start once valve/command and encoder match
  dac_update: next_tick   # realtime: immediate (valve switches on arrival) | next_tick (at the next sample)
  auto_arm: true          # realtime: arm once by itself when the controller streams
  resend_timeout: 0.5     # lockstep: no command for the awaited sample for this long -> publish it once more [s]
  lockstep_timeout: 2.0   # lockstep: no command for the current sample for this long -> ERROR [s]
safety:                   # realtime: the actuator's safety limits (docs/hardware.md section 5)
  watchdog_timeout: 0.1   # no valid command for this long while armed -> fault, 0 V, latched [s]
  max_command_age: 1.5    # [T] a command older than this against the newest sample is rejected
  max_sensor_age: 0.1     # [s] the newest sample older than this (host time) -> stale sensors
  arm_confirm_timeout: 0.5  # [s] the simulated valve reports the armed command's value by then
  theta_min: -1000.0      # [rad] travel limits: off for the simulated plant (set them to test)
  theta_max: 1000.0
  velocity_max: 1.0e+4    # [rad/s] overspeed: off for the simulated plant
  pressure_min: -1.0e+8   # [Pa] pressure limits: off for the simulated plant
  pressure_max: 1.0e+9
plant:
  substeps: 20            # RK4 steps per period (50 us inside 1 ms)
  valve_limit: .inf       # [V]; off in the paper's lockstep scenarios (raw-step baselines ask for hundreds of V)
  encoder_resolution: 0.0 # [rad]; 0 = ideal encoder
  pressure_noise_std: 0.0 # [Pa]
  seed: 0
disturbance:              # eq 60: d1 = 500 sin(pi t / 2) rad/s^2, d2 = 5e5 sin(pi t / 2) rad/s^3
  enabled: true
  d1_amplitude: 500.0
  d1_frequency: 1.5707963267948966
  d2_amplitude: 5.0e+5
  d2_frequency: 1.5707963267948966
realtime:                 # defaults that replace the ones above when mode is realtime
  valve_limit: 10.0       # +-10 V, the valve's input range (real-time and driver use)
