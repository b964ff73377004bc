# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""launch_testing-style helpers for the integration tests: real processes, real DDS.

Nothing here mocks rclpy. Each test gets

- :class:`RosEnv`: a private ``ROS_DOMAIN_ID`` (from domain_coordinator),
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (default discovery multicasts on every
  interface), its own ``ROS_LOG_DIR``, and the repository's sources first on ``PYTHONPATH``;
  children get a copy of ``os.environ`` plus these (the ROS wheels' bootstrapper re-execs
  Python with ``LD_LIBRARY_PATH`` set, which a hand-made environment would lose);
- :class:`ManagedProcess`: a command in its own process group whose merged output is read
  line by line on a thread; :meth:`~ManagedProcess.wait_for_line` waits for a regex;
  :meth:`~ManagedProcess.stop` sends SIGINT, then SIGTERM, then SIGKILL to the group, like
  ``launch``, and returns the exit code;
- :func:`node_command`: ``[sys.executable, '-m', module, '--ros-args', ...]`` in the ``/ehs``
  namespace, so children run the same interpreter and sources as the test;
- :func:`cleanup_shm`: removes the Fast DDS shared-memory files that appeared during the
  test and that no process uses any more (a killed process leaves them, and stale ones can
  silently block traffic in the same domain).

The fixtures that use these live in ``test/conftest.py``.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ehs_bringup.processes import start_in_own_group
from ehs_runtime.version import EHS_PACKAGES

__all__ = [
    'PACKAGES',
    'REPO_ROOT',
    'ManagedProcess',
    'RosEnv',
    'cleanup_shm',
    'node_command',
    'shm_files',
    'spin_until',
]

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGES = EHS_PACKAGES
SHM_DIR = Path('/dev/shm')


@dataclass
class RosEnv:
    """The ROS environment of one test: domain, log folder and the child environment."""

    domain_id: int
    log_dir: Path
    env: dict[str, str] = field(default_factory=dict)

    @classmethod
    def create(
        cls, domain_id: int, log_dir: Path, base: Mapping[str, str] | None = None
    ) -> RosEnv:
        env = dict(os.environ if base is None else base)
        sources = [str(REPO_ROOT / pkg) for pkg in PACKAGES]
        if env.get('PYTHONPATH'):
            sources.append(env['PYTHONPATH'])
        env.update(
            {
                'ROS_DOMAIN_ID': str(domain_id),
                'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'ROS_LOG_DIR': str(log_dir),
                'PYTHONPATH': os.pathsep.join(sources),
                'PYTHONUNBUFFERED': '1',
                'RCUTILS_COLORIZED_OUTPUT': '0',
            }
        )
        env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; conflicts with the discovery range
        log_dir.mkdir(parents=True, exist_ok=True)
        return cls(domain_id, log_dir, env)


def node_command(module: str, *ros_args: str, namespace: str = '/ehs') -> list[str]:
    """``python -m module --ros-args -r __ns:=<namespace> <ros_args>`` with this interpreter."""
    cmd = [sys.executable, '-m', module, '--ros-args']
    if namespace:
        cmd += ['-r', f'__ns:={namespace}']
    return cmd + list(ros_args)


class ManagedProcess:
    """A child process in its own process group with its output captured line by line.

    Parameters
    ----------
    cmd : the command.
    env : its complete environment (start from :attr:`RosEnv.env`).
    name : label used in error messages.
    """

    def __init__(
        self,
        cmd: Sequence[str],
        env: Mapping[str, str],
        name: str = '',
        cwd: str | Path | None = None,
    ) -> None:
        self.cmd = list(cmd)
        self.name = name or Path(self.cmd[0]).name
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._eof = False
        self.proc = start_in_own_group(self.cmd, env, cwd or REPO_ROOT)
        self._reader = threading.Thread(target=self._read, name=f'out-{self.name}', daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip('\n'))
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    @property
    def output(self) -> str:
        """Everything the process printed so far (stdout and stderr merged)."""
        with self._cond:
            return '\n'.join(self.lines)

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait_for_line(self, pattern: str | re.Pattern[str], timeout: float = 10.0) -> re.Match:
        """Wait until a line matches ``pattern`` (regex search); return the match.

        Raises ``TimeoutError`` (with the output so far) on timeout or when the process
        ends without printing it.
        """
        regex = re.compile(pattern) if isinstance(pattern, str) else pattern
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for line in self.lines[seen:]:
                    match = regex.search(line)
                    if match:
                        return match
                seen = len(self.lines)
                left = deadline - time.monotonic()
                if self._eof or left <= 0.0:
                    why = 'exited' if self._eof else 'timed out'
                    raise TimeoutError(
                        f'{self.name} {why} before printing {regex.pattern!r}; output:\n'
                        + '\n'.join(self.lines[-40:])
                    )
                self._cond.wait(left)

    def wait(self, timeout: float = 10.0) -> int:
        """Wait for the process to exit by itself; return its exit code."""
        code = self.proc.wait(timeout=timeout)
        self._reader.join(timeout=2.0)
        return code

    def _signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL to the process group; return the exit code.

        Like ``launch``: a well-behaved node exits on SIGINT. ``killed`` tells whether
        SIGKILL was needed (then the caller should run :func:`cleanup_shm`).
        """
        self.killed = False
        if self.proc.poll() is None:
            for sig, timeout in (
                (signal.SIGINT, sigint_timeout),
                (signal.SIGTERM, sigterm_timeout),
            ):
                self._signal_group(sig)
                try:
                    self.proc.wait(timeout=timeout)
                    break
                except subprocess.TimeoutExpired:
                    continue
            else:
                self.killed = True
                self._signal_group(signal.SIGKILL)
                self.proc.wait(timeout=5.0)
        # Children that outlived the leader (none expected) go with the group.
        self._signal_group(signal.SIGKILL)
        self._reader.join(timeout=2.0)
        return self.proc.returncode


def shm_files() -> set[str]:
    """Names of the Fast DDS shared-memory files in /dev/shm."""
    try:
        prefixes = ('fastrtps_', 'fast_dds', 'sem.fastrtps_')
        return {p.name for p in SHM_DIR.iterdir() if p.name.startswith(prefixes)}
    except OSError:
        return set()


def _files_in_use(names: Iterable[str]) -> set[str]:
    """Which of ``names`` some live process maps or holds open."""
    wanted = set(names)
    used: set[str] = set()
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            maps = (proc / 'maps').read_text()
        except OSError:
            maps = ''
        for name in wanted:
            if name in maps:
                used.add(name)
        try:
            for fd in (proc / 'fd').iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith('/dev/shm/'):
                    used.add(target[len('/dev/shm/') :])
        except OSError:
            continue
    return used & wanted


def _shm_owner(name: str) -> str:
    """The segment a Fast DDS shm file belongs to: the lock file and the port mutex go with
    their segment (``fastrtps_X_el`` and ``sem.fastrtps_X_mutex`` with ``fastrtps_X``)."""
    if name.startswith('sem.') and name.endswith('_mutex'):
        return name[len('sem.') : -len('_mutex')]
    if name.endswith('_el') or name.endswith('_sl'):
        return name[:-3]
    return name


def cleanup_shm(before: set[str]) -> list[str]:
    """Remove the Fast DDS shm files created since ``before`` whose segment no process maps.

    A file goes only with its segment (lock files and the named port mutex are not mapped
    while in use, so they are judged by their segment); a segment that some live process
    maps or holds open is left alone, whoever made it. Returns the removed names.
    """
    new = shm_files() - before
    if not new:
        return []
    segments = {_shm_owner(name) for name in new}
    existing = {name for name in segments if (SHM_DIR / name).exists()}
    in_use = _files_in_use(existing)
    removed = []
    for name in sorted(new):
        if _shm_owner(name) in in_use:
            continue
        try:
            (SHM_DIR / name).unlink()
            removed.append(name)
        except OSError:
            pass
    return removed


def child_processes(pid: int) -> dict[int, str]:
    """Processes whose parent is ``pid``: {pid: command line}."""
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            if ppid == pid:
                out[int(entry.name)] = (entry / 'cmdline').read_bytes().replace(b'\0', b' ')
        except (OSError, ValueError, IndexError):
            continue
    return {k: v.decode(errors='replace') for k, v in out.items()}


def spin_until(
    spinner: Any, condition: Callable[[], bool], timeout: float, what: str = 'condition'
) -> None:
    """Spin ``spinner`` (an ehs_runtime.spinner spinner) until ``condition()``; fail on timeout."""
    deadline = time.monotonic() + timeout
    while not condition():
        left = deadline - time.monotonic()
        if left <= 0.0:
            raise TimeoutError(f'timed out after {timeout} s waiting for {what}')
        spinner.spin_once(timeout_sec=min(left, 0.05))
