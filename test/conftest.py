# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fixtures of the integration tests (``@pytest.mark.ros``): isolated ROS per test.

- ``ros_env``: a :class:`ros_harness.RosEnv` with a private ``ROS_DOMAIN_ID`` held for the
  whole test, localhost-only discovery and a log folder in ``tmp_path``; the test process's
  own environment gets the same discovery range and log folder;
- ``launch``: ``launch(cmd, name=...)`` starts a :class:`ros_harness.ManagedProcess` in that
  environment; every process still running at the end of the test is stopped (SIGINT,
  SIGTERM, SIGKILL) and Fast DDS shm files left by the test are removed;
- ``rclpy_context``: an rclpy ``Context`` initialised on the test's domain, shut down at the
  end; ``make_node(name)`` creates a node in it (destroyed at the end).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ros_harness import ManagedProcess, RosEnv, cleanup_shm, shm_files

from ehs_runtime.dds_profile import PROFILES_ENV, use_default_profile


@pytest.fixture
def ros_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[RosEnv]:
    import domain_coordinator

    before = shm_files()
    with domain_coordinator.domain_id() as domain_id:
        env = RosEnv.create(domain_id, tmp_path / 'ros_log')
        monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        monkeypatch.setenv('ROS_LOG_DIR', str(env.log_dir))
        monkeypatch.delenv('ROS_LOCALHOST_ONLY', raising=False)
        profile = use_default_profile(env.env)
        if profile:
            monkeypatch.setenv(PROFILES_ENV, profile)  # the test's own nodes too
        yield env
    cleanup_shm(before)


@pytest.fixture
def launch(ros_env: RosEnv) -> Iterator[Callable[..., ManagedProcess]]:
    started: list[ManagedProcess] = []

    def start(cmd: list[str], name: str = '') -> ManagedProcess:
        proc = ManagedProcess(cmd, ros_env.env, name=name)
        started.append(proc)
        return proc

    yield start
    for proc in reversed(started):
        proc.stop()


@pytest.fixture
def rclpy_context(ros_env: RosEnv) -> Iterator[object]:
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_env.domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def make_node(rclpy_context: object) -> Iterator[Callable[[str], object]]:
    from rclpy.node import Node

    nodes: list[Node] = []

    def make(name: str, namespace: str = '/ehs') -> Node:
        node = Node(name, namespace=namespace, context=rclpy_context)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()
