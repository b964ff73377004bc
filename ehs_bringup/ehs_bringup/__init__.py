# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Bring-up of the ehs_ppc node graph: the launcher, the composed container, the board
bring-up, the recorder, the live view, the monitor, run isolation and the study command."""
