# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Make these tests import the real ``ehs_plant`` / ``ehs_controller`` packages.

With ``--import-mode=importlib`` (pyproject addopts) pytest cannot resolve
``ehs_controller/test/*.py`` to a module on ``sys.path``, names it
``ehs_controller.test.<file>`` and, before any real import happened, registers the *source
folder* ``<repo>/ehs_controller`` as a namespace package ``ehs_controller``, which hides the
actual package (``ModuleNotFoundError: No module named 'ehs_controller.funnel'``). This
conftest is imported first: it drops such stand-ins and imports the real packages. It is a
no-op when they are already imported (e.g. by a workspace-level conftest).
"""

from __future__ import annotations

import importlib
import sys

for _name in ('ehs_plant', 'ehs_controller'):
    _module = sys.modules.get(_name)
    if _module is not None and getattr(_module, '__file__', None) is None:
        del sys.modules[_name]
    importlib.import_module(_name)
