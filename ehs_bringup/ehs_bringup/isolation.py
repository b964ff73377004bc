# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""What keeps two runs on one machine apart: a DDS domain of their own, a bag of their own.

- :func:`claim_domain`: the run's ``ROS_DOMAIN_ID``. Without one in the environment a free
  domain is taken with domain_coordinator (a port lock, the one the tests use too); with one,
  that domain is used. Either way the run also holds an ehs lock on its domain (a bound port,
  :data:`LOCK_PORT_BASE` + domain), so a second ``ehs_launch`` on the same domain is refused
  at once instead of mixing its messages into the first run's graph. The locks are released
  when the process ends, however it ends (the kernel closes the sockets).
- :func:`run_bag_name`: the bag folder the launcher names for its recorder: scenario,
  controller, time and a random run id. The launcher reads exactly that folder back; it
  never picks "the newest bag" (which could be another run's).
"""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import MutableMapping
from contextlib import ExitStack
from dataclasses import dataclass, field

from ehs_runtime.errors import ConfigError
from ehs_workbench.bag.format import bag_name

__all__ = ['DOMAIN_ENV', 'LOCK_PORT_BASE', 'DomainClaim', 'claim_domain', 'run_bag_name']

DOMAIN_ENV = 'ROS_DOMAIN_ID'
#: Port of the ehs lock on domain 0 (domain_coordinator uses 32768 + 1..100; these are apart).
LOCK_PORT_BASE = 33100
_MAX_DOMAIN = 232  # the largest domain id Fast DDS accepts with the default port mapping


@dataclass
class DomainClaim:
    """The domain a run holds until :meth:`release` (or the process ends)."""

    domain: int
    chosen: bool  # taken from domain_coordinator (False: ROS_DOMAIN_ID was given)
    _locks: ExitStack = field(default_factory=ExitStack, repr=False)

    def release(self) -> None:
        self._locks.close()


def _lock(domain: int) -> socket.socket | None:
    """Bind the ehs lock port of ``domain``; ``None`` if another process holds it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind(('127.0.0.1', LOCK_PORT_BASE + domain))
    except OSError:
        sock.close()
        return None
    return sock


def claim_domain(env: MutableMapping[str, str] | None = None) -> DomainClaim:
    """Claim this run's domain and write it into ``env`` (default ``os.environ``).

    Raises :class:`~ehs_runtime.errors.ConfigError` when ``ROS_DOMAIN_ID`` is not a domain
    id, when another ehs run holds that domain, or when no domain is free.
    """
    target = os.environ if env is None else env
    given = target.get(DOMAIN_ENV, '').strip()
    if given:
        if not given.isdigit() or int(given) > _MAX_DOMAIN:
            raise ConfigError(f'{DOMAIN_ENV}={given!r} is not a domain id in [0, {_MAX_DOMAIN}]')
        domain = int(given)
        sock = _lock(domain)
        if sock is None:
            raise ConfigError(
                f'{DOMAIN_ENV}={domain} is used by another ehs run on this machine; unset '
                f'{DOMAIN_ENV} to run in a free domain, or wait for that run to end'
            )
        locks = ExitStack()
        locks.callback(sock.close)
        return DomainClaim(domain, False, locks)
    import domain_coordinator

    with ExitStack() as tried:  # domains held by others' ehs locks, released at the end
        for _ in range(100):
            held = ExitStack()
            try:
                domain = held.enter_context(domain_coordinator.domain_id())
            except RuntimeError:
                break
            sock = _lock(domain)
            if sock is not None:
                held.callback(sock.close)
                target[DOMAIN_ENV] = str(domain)
                return DomainClaim(domain, True, held)
            tried.enter_context(held)  # kept until the end, so the next try is another
    raise ConfigError('no free ROS domain on this machine (every domain 1-100 is in use)')


def run_bag_name(scenario: str, controller: str) -> str:
    """``<scenario>_<controller>_<YYYYmmdd-HHMMSS>_<run id>``: one run's bag folder."""
    return f'{bag_name(scenario, controller)}_{uuid.uuid4().hex[:8]}'
