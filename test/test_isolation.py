# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Two runs on one machine do not interfere (docs/reliability.md, isolation rows).

- in process: :func:`ehs_bringup.isolation.claim_domain` gives two runs two domains, refuses
  a domain another ehs run holds, and refuses a ``ROS_DOMAIN_ID`` that is not a domain id;
- a launcher given a domain that another run holds exits 2 before any node starts;
- two ``ehs_launch`` runs at once, same scenario name and controller, same bag folder, no
  ``ROS_DOMAIN_ID``: each takes its own domain, both finish with exit 0, and each table is
  the one of its own bag (the runs have different lengths, so a swap would show).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest
import yaml

from ehs_bringup.isolation import DOMAIN_ENV, claim_domain, run_bag_name
from ehs_runtime.errors import ConfigError
from ehs_workbench.analyze import run_result
from ehs_workbench.bag.run import load_run
from ehs_workbench.scenario import scenario_path


def _launcher(*args: str) -> list[str]:
    return [sys.executable, '-m', 'ehs_bringup.launcher', *args]


def test_two_claims_get_two_domains_and_a_held_domain_is_refused():
    first_env: dict[str, str] = {}
    second_env: dict[str, str] = {}
    first = claim_domain(first_env)
    try:
        second = claim_domain(second_env)
        try:
            assert first.chosen
            assert second.chosen
            assert first.domain != second.domain
            assert first_env[DOMAIN_ENV] == str(first.domain)
            with pytest.raises(ConfigError, match=f'{DOMAIN_ENV}={first.domain} is used by'):
                claim_domain({DOMAIN_ENV: str(first.domain)})
        finally:
            second.release()
        again = claim_domain({DOMAIN_ENV: str(second.domain)})  # released: free again
        assert not again.chosen
        assert again.domain == second.domain
        again.release()
    finally:
        first.release()
    for bad in ('x', '-1', '233'):
        with pytest.raises(ConfigError, match='is not a domain id'):
            claim_domain({DOMAIN_ENV: bad})


def test_run_bag_names_differ_between_runs():
    names = {run_bag_name('case1', 'proposed') for _ in range(50)}
    assert len(names) == 50
    assert all(n.startswith('case1_proposed_') for n in names)


@pytest.mark.ros
def test_a_launch_on_a_domain_held_by_another_run_is_refused(launch, ros_env, tmp_path: Path):
    held = claim_domain({DOMAIN_ENV: str(ros_env.domain_id)})
    try:
        proc = launch(_launcher('--scenario', 'case1', '--no-record'), 'launch')
        assert proc.wait(timeout=60.0) == 2, proc.output
    finally:
        held.release()
    assert f'{DOMAIN_ENV}={ros_env.domain_id} is used by another ehs run' in proc.output
    assert 'graph' not in proc.output, 'no node was started'


def _short_case2(tmp_path: Path, duration: float) -> Path:
    data = yaml.safe_load(scenario_path('case2').read_text())
    body = data['scenario']
    body['name'] = 'twin'  # the same name for both runs: their bags differ only by run id
    body['duration'] = duration
    body['metrics'] = {'windows': [[0.0, duration]]}
    path = tmp_path / f'twin_{duration}.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


_STALL_AT_START = 'no valve/command stamped t = 0 ns (sample 0)'


def _start_two(env: dict[str, str], tmp_path: Path, bag_dir: Path) -> dict:
    from ros_harness import ManagedProcess

    runs = {}
    for duration in (0.3, 0.6):
        out = tmp_path / f'{duration}.json'
        cmd = _launcher(
            '--scenario',
            str(_short_case2(tmp_path, duration)),
            '--controller',
            'deso_bc',
            '--bag-dir',
            str(bag_dir),
            '--json',
            str(out),
        )
        runs[duration] = (ManagedProcess(cmd, env, name=f'launch {duration}'), out)
    return runs


@pytest.mark.ros
@pytest.mark.slow
def test_two_launches_at_once_use_their_own_domain_and_bag(ros_env, tmp_path: Path):
    env = {k: v for k, v in ros_env.env.items() if k != DOMAIN_ENV}  # as a user starts it
    bag_dir = tmp_path / 'bags'
    # Known open defect (docs/reliability.md): on a loaded machine a lockstep graph can lose
    # its very first sample although every node reported its inputs matched, and then
    # stalls at t = 0 (the plant logs it). That is not isolation: such a pair is run again,
    # once; any other failure fails the test.
    for attempt in range(2):
        shutil.rmtree(bag_dir, ignore_errors=True)
        runs = _start_two(env, tmp_path, bag_dir)
        try:
            codes = [proc.wait(timeout=240.0) for proc, _ in runs.values()]
        finally:
            for proc, _ in runs.values():
                proc.stop()
        stalled = any(_STALL_AT_START in proc.output for proc, _ in runs.values())
        if codes == [0, 0] or not stalled or attempt == 1:
            break
    for proc, _ in runs.values():
        assert proc.wait(timeout=1.0) == 0, proc.output
    domains = set()
    for duration, (proc, out) in runs.items():
        domains.add(proc.wait_for_line(r'ROS domain (\d+) \(free\)', timeout=1.0).group(1))
        bag = Path(proc.wait_for_line(r'metrics from the recorded bag (\S+)', timeout=1.0)[1])
        assert bag.parent == bag_dir.resolve()
        result = json.loads(out.read_text())['twin']['deso_bc']
        own = run_result(load_run(bag))
        assert result['samples'] == own['samples']
        assert result['samples'] == pytest.approx(duration / 1.0e-3, abs=1)
        for key in ('Me', 'mu', 'sigma'):
            assert result[key] == own[key]
    assert len(domains) == 2, 'each run took its own domain'
    assert len(list(bag_dir.iterdir())) == 2
