# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Child processes the way ``ros2 launch`` handles them, without the launch package.

Each child runs in its own process group, its output is prefixed with ``[name]`` and
forwarded line by line, and it is stopped like launch stops a node: SIGINT, then SIGTERM,
then SIGKILL, each after a grace period.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TextIO

__all__ = ['Child', 'ProcessGroup', 'start_in_own_group']


def start_in_own_group(
    argv: Sequence[str], env: Mapping[str, str], cwd: str | Path | None = None
) -> subprocess.Popen[str]:
    """Start ``argv`` in its own process group (a new session, so a signal to the group
    reaches its children too), stdin closed, stdout and stderr merged into one line-buffered
    text pipe."""
    return subprocess.Popen(
        list(argv),
        env=dict(env),
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
        start_new_session=True,
    )


class Child:
    """One child process with prefixed, forwarded output."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        env: Mapping[str, str],
        sink: TextIO | None = None,
        on_line: Callable[[str, str], None] | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self._sink = sink if sink is not None else sys.stdout
        self._on_line = on_line
        self._lock = threading.Lock()
        self.proc = start_in_own_group(self.argv, env)
        self._reader = threading.Thread(target=self._pump, name=f'out-{name}', daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.rstrip('\n')
            with self._lock:
                print(f'[{self.name}] {line}', file=self._sink, flush=True)
            if self._on_line is not None:
                self._on_line(self.name, line)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        return self.proc.poll()

    def cpu_seconds(self) -> float | None:
        """CPU time [s] (user + system) the running child has used so far; None once gone."""
        try:
            fields = Path(f'/proc/{self.proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the child's whole process group (ignored if already gone)."""
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def wait(self, timeout: float | None = None) -> int | None:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def join_output(self, timeout: float = 2.0) -> None:
        self._reader.join(timeout)


class ProcessGroup:
    """The children of one launch, stopped together."""

    def __init__(self, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> None:
        self.children: list[Child] = []
        self.sigint_timeout = sigint_timeout
        self.sigterm_timeout = sigterm_timeout

    def add(self, child: Child) -> Child:
        self.children.append(child)
        return child

    def first_exited(self) -> Child | None:
        """A child that has exited, if any."""
        for child in self.children:
            if child.poll() is not None:
                return child
        return None

    def stop(
        self, log: Callable[[str], None] | None = None, last: Sequence[str] = ('recorder',)
    ) -> dict[str, int]:
        """Stop the children one after another, newest first and those named in ``last`` at
        the end (the recorder takes what the others still publish): each gets SIGINT, then
        SIGTERM, then SIGKILL, each after a grace period. Returns the exit codes.

        One after another, not all at once: Fast DDS participants destroyed at the same
        instant by several processes can hang in ``destroy_participant``, which the grace
        periods would then turn into a SIGKILL.
        """
        order = [c for c in reversed(self.children) if c.name not in last]
        order += [c for c in self.children if c.name in last]
        for child in order:
            self._stop_one(child, log)
        codes = {}
        for child in self.children:
            child.join_output()
            code = child.poll()
            codes[child.name] = -9 if code is None else code
        return codes

    def _stop_one(self, child: Child, log: Callable[[str], None] | None) -> None:
        escalation = (
            (signal.SIGINT, self.sigint_timeout),
            (signal.SIGTERM, self.sigterm_timeout),
            (signal.SIGKILL, 5.0),
        )
        for sig, grace in escalation:
            if child.poll() is not None:
                return
            if log is not None and sig != signal.SIGINT:
                log(f'sending {signal.Signals(sig).name} to {child.name}')
            child.signal(sig)
            child.wait(grace)
