# Defaults of the live view node (ehs_bringup/live_view_node.py, docs/visualisation.md): each
# key is a ROS parameter of the node `live_view`, overridable with `-p name:=value`.
live_view:
  host: 127.0.0.1          # bind address: this machine only unless told otherwise
  port: 8765               # Foxglove WebSocket port (the app's default); 0 = any free port
  max_rate: 100.0          # [Hz] wake this often, forward the newest message of each topic; 0 = all
  depth: 100               # KEEP_LAST depth of /diagnostics, setpoint (and of all with max_rate 0)
  batch_period: 0.02       # [s] with max_rate 0: wake this often, forward all that queued
  nice: 19                 # niceness of the view's threads: 19 = takes only the CPU the loop leaves
  control: none            # none | sim | hardware: setpoints and parameter changes from clients
  actuator: sim            # sim | hardware: what the launcher started as the plant
  # Soft position limits of a setpoint sent from Foxglove [rad]: half a turn each way. The
  # shipped scenarios stay inside (their largest target is the 3 rad step of step3_*).
  setpoint_min: -3.141592653589793
  setpoint_max: 3.141592653589793
  service_timeout: 2.0     # [s] wait for a loop node's parameter service
