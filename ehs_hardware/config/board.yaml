# The I/O board of the real rig (docs/hardware.md): where it is, how it updates the DAC, and
# the calibration from its raw codes to SI units. The emulated board (ehs_board_emulator)
# reads the same file, so the emulator and a driver agree unless a test says otherwise.
board:
  host: 127.0.0.1          # board IP (the emulator binds here)
  port: 50700              # board UDP port
  dac_update: immediate    # immediate (DAC written on arrival) | next_tick (at the next sample)
  watchdog_ms: 50          # board watchdog: no valid command for this long -> 0 V, amplifier off
  max_command_age: 2       # board accepts a command answering one of its last N+1 samples
calibration:
  encoder:                 # theta = direction * resolution * (counts - zero_count)
    resolution: 1.5339807878856412e-4   # [rad/count]: 2 pi / 40960 (10240-line encoder, x4)
    zero_count: 0          # [counts] the reading at theta = 0
    direction: 1           # +1 or -1: counting direction relative to REP 103 positive rotation
  pressure_a:              # P = gain * adc + offset, chamber A (P1)
    gain: 381.4697265625   # [Pa/count]: 250 bar over 65536 counts
    offset: 0.0            # [Pa]
  pressure_b:              # chamber B (P2)
    gain: 381.4697265625
    offset: 0.0
  valve:                   # dac = round_half_up(dac_offset + dac_per_volt * v), v [V] at the amplifier input
    dac_per_volt: 3276.7   # [counts/V]; negative for inverted wiring
    dac_offset: 0.0        # [counts] the code that outputs 0 V
    dac_min: -32768        # [counts] the DAC's code range
    dac_max: 32767
    volt_min: -10.0        # [V] the amplifier's input range; v is clamped to it
    volt_max: 10.0
    null_offset: 0.0       # [V] input voltage at which the valve is hydraulically centred
