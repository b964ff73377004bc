# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The emulated I/O board: the simulated plant behind the board's UDP protocol
(``ehs_board_emulator``), with its DAC, watchdog and injected faults."""
