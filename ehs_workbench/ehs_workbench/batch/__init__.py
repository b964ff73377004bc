# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The batched closed-loop engine: many runs stepped by compiled kernels in one process."""
