# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The workspace builds with colcon (as a ROS user would) and a built executable runs.

Builds every package into a temporary build/install base with the venv's colcon, checks
that every console script, package.xml and config file is installed where ROS tools look for
them, then starts the installed plant node with a bad parameter: it must refuse to start with a
message naming the parameter, and it must be running the installed code, not the sources.
"""

from __future__ import annotations

import ast
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ehs_runtime.version import EHS_PACKAGES

REPO = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES

pytestmark = pytest.mark.slow


def console_scripts(setup_py: Path) -> list[str]:
    """Executable names of ``entry_points['console_scripts']`` in a setup.py (parsed, not run)."""
    tree = ast.parse(setup_py.read_text(encoding='utf-8'))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            for kw in node.keywords:
                if kw.arg == 'entry_points':
                    entry_points = ast.literal_eval(kw.value)
                    return [
                        spec.split('=', 1)[0].strip()
                        for spec in entry_points.get('console_scripts', [])
                    ]
    return []


def config_files(pkg: str) -> list[Path]:
    """Files under ``<pkg>/config`` relative to it (installed to share/<pkg>/config)."""
    root = REPO / pkg / 'config'
    return sorted(p.relative_to(root) for p in root.rglob('*') if p.is_file())


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp('colcon')
    colcon = Path(sys.executable).parent / 'colcon'  # the venv's bin dir, not resolved
    assert colcon.is_file(), f'{colcon} missing: install requirements-dev.txt into the venv'
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)  # build from the sources alone
    proc = subprocess.run(
        [
            str(colcon),
            '--log-base',
            str(tmp / 'log'),
            'build',
            '--base-paths',
            str(REPO),
            '--build-base',
            str(tmp / 'build'),
            '--install-base',
            str(tmp / 'install'),
        ],
        cwd=tmp,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return tmp / 'install'


def installed_env(install: Path, domain: int) -> dict[str, str]:
    """The environment ``source install/setup.sh`` gives, built by hand: installed code first."""
    env = dict(os.environ)
    site = [
        str(p) for pkg in PACKAGES for p in (install / pkg / 'lib').glob('python3.*/site-packages')
    ]
    assert len(site) == len(PACKAGES), site
    env['PYTHONPATH'] = os.pathsep.join(site)
    prefixes = [str(install / pkg) for pkg in PACKAGES]
    old = env.get('AMENT_PREFIX_PATH')
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes + ([old] if old else []))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_LOG_DIR'] = str(install.parent / 'ros_log')
    return env


def interpreter_of(script: Path) -> str:
    first = script.read_text(encoding='utf-8').splitlines()[0]
    assert first.startswith('#!'), first
    return first[2:].strip()


#: The packages with executables (ehs_runtime, the foundation, has none).
WITH_EXECUTABLES = tuple(pkg for pkg in PACKAGES if console_scripts(REPO / pkg / 'setup.py'))


def test_every_package_but_the_foundation_has_executables():
    assert set(PACKAGES) - set(WITH_EXECUTABLES) == {'ehs_runtime'}


@pytest.mark.parametrize('pkg', WITH_EXECUTABLES)
def test_every_console_script_is_installed_under_lib_pkg(workspace, pkg):
    for name in console_scripts(REPO / pkg / 'setup.py'):
        exe = workspace / pkg / 'lib' / pkg / name
        assert exe.is_file(), exe
        assert os.access(exe, os.X_OK), exe


@pytest.mark.parametrize('pkg', PACKAGES)
def test_package_xml_marker_and_config_are_installed_in_share(workspace, pkg):
    share = workspace / pkg / 'share'
    assert (share / pkg / 'package.xml').read_bytes() == (REPO / pkg / 'package.xml').read_bytes()
    assert (share / 'ament_index' / 'resource_index' / 'packages' / pkg).is_file()
    for rel in config_files(pkg):
        assert (share / pkg / 'config' / rel).is_file(), rel


def test_each_config_is_installed_with_the_package_that_reads_it(workspace):
    for pkg, name in (
        ('ehs_runtime', 'model.yaml'),
        ('ehs_runtime', 'loop.yaml'),
        ('ehs_runtime', 'fastdds_profiles.xml'),
        ('ehs_hardware', 'board.yaml'),
        ('ehs_plant', 'plant.yaml'),
        ('ehs_workbench', 'scenarios/case1.yaml'),
    ):
        assert (workspace / pkg / 'share' / pkg / 'config' / name).is_file(), (pkg, name)


def test_installed_code_and_config_are_the_ones_imported(workspace):
    import domain_coordinator

    exe = workspace / 'ehs_plant' / 'lib' / 'ehs_plant' / 'plant_node'
    probe = (
        'import json, importlib.metadata as md, ehs_plant, ehs_runtime.model\n'
        'from ehs_runtime.config import config_path, load_model\n'
        'print(json.dumps({"pkg": ehs_plant.__file__,'
        ' "dist": str(md.distribution("ehs_plant").locate_file("")),'
        ' "yaml": str(config_path("ehs_runtime", "model.yaml")),'
        ' "model": load_model().as_dict()}))\n'
    )
    with domain_coordinator.domain_id() as domain:
        proc = subprocess.run(
            [interpreter_of(exe), '-c', probe],
            env=installed_env(workspace, domain),
            cwd=workspace.parent,
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    for key, pkg in (('pkg', 'ehs_plant'), ('dist', 'ehs_plant'), ('yaml', 'ehs_runtime')):
        install = (workspace / pkg).resolve()
        assert Path(found[key]).resolve().is_relative_to(install), (key, found[key])
    assert found['model'] == {
        'J': 0.2,
        'B': 90.0,
        'Dm': 5.8e-5,
        'beta_e': 7e8,
        'kt': 1.1969e-8,
        'Ct': 1e-12,
        'Ps': 1e7,
        'Af': 10.0,
        'Vt': 1.16e-4,
        'friction_gain': 100.0,
        'sqrt_floor': 1e3,
    }


def test_installed_plant_node_refuses_negative_inertia(workspace):
    import domain_coordinator

    exe = workspace / 'ehs_plant' / 'lib' / 'ehs_plant' / 'plant_node'
    with domain_coordinator.domain_id() as domain:
        proc = subprocess.run(
            [str(exe), '--ros-args', '-p', 'true_J:=-0.2'],
            env=installed_env(workspace, domain),
            cwd=workspace.parent,
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
    output = proc.stdout + proc.stderr
    assert proc.returncode != 0, output
    assert 'true_J' in output, output
    assert 'Traceback' not in output, output  # a clear message, not a crash


def test_installed_board_emulator_streams_and_exits(workspace):
    """The colcon-installed ehs_board_emulator finds the installed board.yaml (ehs_hardware's),
    binds a free port, runs its sample loop and ends by itself after --duration."""
    import domain_coordinator

    exe = workspace / 'ehs_plant' / 'lib' / 'ehs_plant' / 'ehs_board_emulator'
    assert (
        workspace / 'ehs_hardware' / 'share' / 'ehs_hardware' / 'config' / 'board.yaml'
    ).is_file()
    with domain_coordinator.domain_id() as domain:
        proc = subprocess.run(
            [str(exe), '--port', '0', '--duration', '0.2', '--no-disturbance', '--insecure'],
            env=installed_env(workspace, domain),
            cwd=workspace.parent,
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    assert proc.returncode == 0, proc.stderr
    assert 'listening on udp 127.0.0.1:' in proc.stdout, proc.stdout
    assert 'samples=' in proc.stderr, proc.stderr


def test_installed_valve_driver_drives_the_installed_emulator(workspace):
    """The colcon-installed valve_driver_node refuses to start without a valve_limit (exit 2,
    one line), and in a dry run reads the installed emulator's authenticated frames in SI
    units, under a rig key the installed emulator wrote (``--new-key``)."""
    import domain_coordinator

    lib = workspace / 'ehs_plant' / 'lib' / 'ehs_plant'
    driver_exe = workspace / 'ehs_hardware' / 'lib' / 'ehs_hardware' / 'valve_driver_node'
    with domain_coordinator.domain_id() as domain:
        env = installed_env(workspace, domain)
        refused = subprocess.run(
            [str(driver_exe), '--ros-args', '-p', 'board:=udp://127.0.0.1:9'],
            env=env,
            cwd=workspace.parent,
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        assert refused.returncode == 2, refused.stdout + refused.stderr
        assert refused.stderr.strip().count('\n') == 0
        assert 'valve_limit' in refused.stderr
        key = workspace.parent / 'rig.key'
        made = subprocess.run(
            [str(lib / 'ehs_board_emulator'), '--key-file', str(key), '--new-key'],
            env=env,
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        assert made.returncode == 0, made.stderr
        assert key.stat().st_mode & 0o077 == 0  # readable by its owner only
        board = ['--port', '0', '--duration', '20', '--key-file', str(key)]
        emulator = subprocess.Popen(
            [str(lib / 'ehs_board_emulator'), *board],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        try:
            assert emulator.stdout is not None
            port = re.search(r'udp [\d.]+:(\d+)', emulator.stdout.readline()).group(1)
            driver = subprocess.Popen(
                [
                    str(driver_exe),
                    '--ros-args',
                    '-p',
                    f'board:=udp://127.0.0.1:{port}',
                    '-p',
                    'valve_limit:=1.0',
                    '-p',
                    f'key_file:={key}',
                    '-p',
                    'dry_run:=true',
                ],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            assert driver.stdout is not None
            deadline = time.monotonic() + 30.0
            line = ''
            while 'dry run: seq' not in line and time.monotonic() < deadline:
                line = driver.stdout.readline()
            assert 'theta' in line, line
            driver.send_signal(signal.SIGINT)
            assert driver.wait(timeout=15) == 0
        finally:
            emulator.terminate()
            emulator.wait(timeout=15)
