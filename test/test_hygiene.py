# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Workspace hygiene: licence headers, ROS-free algorithm cores, complete package metadata.

These replace the ament_copyright / ament_xmllint checks of a ROS build farm: the
wheels for those linters are not all on PyPI.
"""

from __future__ import annotations

import ast
import configparser
import json
import os
import re
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ehs_runtime.version import EHS_PACKAGES

REPO = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES
HEADER = ('# Copyright 2026 The ehs_ppc Authors', '# SPDX-License-Identifier: Apache-2.0')

MUST_BE_ROS_FREE = (
    'ehs_runtime.model',
    'ehs_runtime.params',
    'ehs_runtime.wire',
    'ehs_plant.simulator',
    'ehs_hardware.board.protocol',
    'ehs_workbench.offline',
    'ehs_workbench.bag.reader',
    'ehs_workbench.bag.run',
    'ehs_workbench.provenance',
)


#: Top-level names that are ROS: rclpy and every message or ROS Python package.
_ROS_TOP = ('rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'rmw', 'builtin_interfaces')


def _top_level(body: list[ast.stmt]) -> list[ast.stmt]:
    """The statements run at import: the body, into ``try`` blocks, not ``if TYPE_CHECKING``
    blocks nor functions (a lazy import inside a function is not loaded by importing)."""
    out: list[ast.stmt] = []
    for node in body:
        if isinstance(node, ast.Try):
            out += _top_level(node.body + node.orelse + node.finalbody)
            for handler in node.handlers:
                out += _top_level(handler.body)
        elif isinstance(node, ast.If) and 'TYPE_CHECKING' not in ast.unparse(node.test):
            out += _top_level(node.body + node.orelse)
        else:
            out.append(node)
    return out


def _module_imports() -> dict[str, set[str]]:
    """{module: what it imports when imported} for every module of the packages (sources)."""
    out: dict[str, set[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg / pkg).rglob('*.py')):
            parts = path.relative_to(REPO / pkg).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            names: set[str] = set()
            for node in _top_level(ast.parse(path.read_text(encoding='utf-8')).body):
                if isinstance(node, ast.Import):
                    names.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names.add(node.module)
                    names.update(f'{node.module}.{alias.name}' for alias in node.names)
            out[name] = names
    return out


def _ros_modules() -> list[str]:
    """The modules that import ROS, directly or through another module of ours (``ast``)."""
    imports = _module_imports()
    ros = {
        mod
        for mod, names in imports.items()
        if any(n.split('.')[0] in _ROS_TOP or n.split('.')[0].endswith('_msgs') for n in names)
        or any(n.split('.')[0].endswith('_srvs') for n in names)
    }
    grew = True
    while grew:
        before = len(ros)
        ros |= {mod for mod, names in imports.items() if names & ros}
        grew = len(ros) > before
    return sorted(ros)


#: Modules allowed to import rclpy: those whose imports reach ROS (nodes and their ROS glue).
#: Every other module must import with rclpy unimportable (the probe below).
ROS_MODULES = _ros_modules()


def _python_files() -> list[Path]:
    out = subprocess.run(
        ['git', 'ls-files', '--cached', '--others', '--exclude-standard', '-z', '--', '*.py'],
        cwd=REPO,
        check=True,
        capture_output=True,
    ).stdout.decode()
    files = [REPO / name for name in out.split('\0') if name]
    return sorted(f for f in files if f.is_file())  # skip files deleted in the work tree


# --- (a) licence header -----------------------------------------------------------------------


def test_every_python_file_starts_with_the_licence_header():
    files = _python_files()
    assert any(f.name == 'model.py' for f in files), 'git ls-files found no sources'
    bad = []
    for path in files:
        with open(path, encoding='utf-8') as stream:
            head = tuple(stream.readline().rstrip('\r\n') for _ in range(2))
        if head != HEADER:
            bad.append(f'{path.relative_to(REPO)}: {head!r}')
    assert not bad, 'missing or wrong licence header:\n' + '\n'.join(bad)


# --- (b) algorithm cores import without ROS ---------------------------------------------------

_PROBE = textwrap.dedent(
    r"""
    import importlib, json, os, sys, traceback

    BLOCKED_TOP = {'rclpy', 'builtin_interfaces', 'rosidl_runtime_py', 'rosidl_parser',
                   'rmw', 'launch', 'launch_ros', 'message_filters', 'rosbag2_py'}

    def blocked(name):
        top = name.split('.')[0]
        return top in BLOCKED_TOP or top.endswith('_msgs') or top.startswith('tf2')

    class NoRos:
        def find_spec(self, name, path=None, target=None):
            if blocked(name):
                raise ImportError(f'{name} is unavailable in this test (no ROS)')
            return None

    sys.meta_path.insert(0, NoRos())
    for name in list(sys.modules):
        if blocked(name):
            del sys.modules[name]

    try:
        import rclpy  # noqa: F401
        sanity = 'rclpy imported despite the blocker'
    except ImportError:
        sanity = 'ok'

    repo, packages, ros = sys.argv[1], sys.argv[2].split(','), set(sys.argv[3].split(','))

    def modules(pkg):
        root = os.path.join(repo, pkg, pkg)
        for folder, dirs, files in os.walk(root):
            dirs[:] = sorted(d for d in dirs
                             if os.path.isfile(os.path.join(folder, d, '__init__.py')))
            rel = os.path.relpath(folder, os.path.join(repo, pkg))
            dotted = rel.replace(os.sep, '.')
            for f in sorted(files):
                if f.endswith('.py'):
                    yield dotted if f == '__init__.py' else dotted + '.' + f[:-3]

    checked, skipped, failed = [], [], {}
    for pkg in packages:
        for mod in modules(pkg):
            if mod in ros:
                skipped.append(mod)
                continue
            checked.append(mod)
            try:
                importlib.import_module(mod)
            except BaseException:
                failed[mod] = traceback.format_exc(limit=-4)
    leaked = sorted(n for n in sys.modules if blocked(n))
    files = {m: getattr(sys.modules.get(m), '__file__', None) for m in checked}
    print(json.dumps({'sanity': sanity, 'checked': checked, 'skipped': skipped,
                      'failed': failed, 'leaked': leaked, 'files': files}))
    """
)


def _ros_path(module: str) -> list[str]:
    """The modules of ours that ``module`` imports and that import ROS."""
    return sorted(set(_module_imports().get(module, set())) & set(ROS_MODULES))


@pytest.fixture(scope='module')
def ros_free_probe() -> dict:
    env = dict(os.environ)
    sources = [str(REPO / pkg) for pkg in PACKAGES]  # the sources, not an installed copy
    env['PYTHONPATH'] = os.pathsep.join(sources)
    proc = subprocess.run(
        [sys.executable, '-c', _PROBE, str(REPO), ','.join(PACKAGES), ','.join(ROS_MODULES)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_rclpy_blocker_really_blocks(ros_free_probe):
    assert ros_free_probe['sanity'] == 'ok'


def test_ros_free_module_list_is_nonempty_and_holds_the_plant_core(ros_free_probe):
    checked = ros_free_probe['checked']
    assert checked
    for name in MUST_BE_ROS_FREE:
        assert name in checked, f'{name} imports ROS (through {_ros_path(name)})'
    for pkg in PACKAGES:
        assert pkg in checked


def test_probe_imported_the_source_tree(ros_free_probe):
    for name, path in ros_free_probe['files'].items():
        if path is not None and name not in ros_free_probe['failed']:
            assert Path(path).resolve().is_relative_to(REPO), (name, path)


def test_every_algorithm_core_imports_without_rclpy(ros_free_probe):
    failed = ros_free_probe['failed']
    assert not failed, 'modules that need ROS or fail to import:\n' + '\n'.join(
        f'--- {name}\n{tb}' for name, tb in failed.items()
    )
    assert not ros_free_probe['leaked']


# --- (c) package metadata ---------------------------------------------------------------------

PLACEHOLDERS = re.compile(r'TODO|FIXME|package description|^\s*$', re.IGNORECASE)


def _setup_value(text: str, key: str) -> str | None:
    match = re.search(rf'\b{key}\s*=\s*[\'"]([^\'"]+)[\'"]', text)
    return match.group(1) if match else None


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_xml_is_format3_with_real_metadata(pkg):
    path = REPO / pkg / 'package.xml'
    root = ET.parse(path).getroot()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == pkg
    description = (root.findtext('description') or '').strip()
    assert len(description) > 20, description
    assert not PLACEHOLDERS.search(description), description
    assert [e.text for e in root.findall('license')] == ['Apache-2.0']
    maintainers = root.findall('maintainer')
    assert maintainers, 'no maintainer'
    for m in maintainers:
        assert (m.text or '').strip()
        assert re.fullmatch(r'[^@\s]+@[^@\s]+\.\w+', m.get('email', ''))
    assert root.findtext('export/build_type') == 'ament_python'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_setup_py_agrees_with_package_xml(pkg):
    root = ET.parse(REPO / pkg / 'package.xml').getroot()
    setup = (REPO / pkg / 'setup.py').read_text(encoding='utf-8')
    assert _setup_value(setup, 'package_name') == pkg
    assert _setup_value(setup, 'version') == root.findtext('version')
    assert _setup_value(setup, 'license') == 'Apache-2.0'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_ament_resource_marker_exists(pkg):
    assert (REPO / pkg / 'resource' / pkg).is_file()


@pytest.mark.parametrize('pkg', PACKAGES)
def test_setup_cfg_installs_scripts_under_lib_pkg(pkg):
    cfg = configparser.ConfigParser(interpolation=None)
    assert cfg.read(REPO / pkg / 'setup.cfg', encoding='utf-8')
    assert cfg.get('install', 'install_scripts') == f'$base/lib/{pkg}'
    assert cfg.get('develop', 'script_dir') == f'$base/lib/{pkg}'


@pytest.mark.parametrize('pkg', PACKAGES)
def test_no_template_leftovers_in_package_files(pkg):
    for name in ('package.xml', 'setup.py', 'setup.cfg'):
        text = (REPO / pkg / name).read_text(encoding='utf-8')
        assert 'TODO' not in text, f'{pkg}/{name}'
