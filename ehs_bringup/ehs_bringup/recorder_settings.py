# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The parameters of the recorder (node ``recorder``, :mod:`ehs_bringup.recorder_node`).

:data:`RECORDER_PARAMETERS` declares them, in order: :class:`RecorderSettings`, then the
string arrays ``topics`` (what to record, default :data:`DEFAULT_TOPICS`) and ``feed_topics``
(those taken from the composed process's ``record_feed``), which :func:`check_topics` checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehs_runtime.contract import TOPIC_TYPES
from ehs_runtime.errors import ParameterError
from ehs_runtime.node_parameters import NodeParameters, Settings, StringArray, Value
from ehs_runtime.params import FieldError, Params, Spec, param
from ehs_workbench.bag.writer import COMPRESSIONS

__all__ = [
    'DEFAULT_TOPICS',
    'FEED_TOPICS',
    'RECORDER_PARAMETERS',
    'SETTINGS',
    'TOPICS',
    'RecorderSettings',
    'check_topics',
]

#: What the recorder records by default: every topic of docs/spec.md §6.
DEFAULT_TOPICS = tuple(TOPIC_TYPES)
_TOPICS_HELP = 'topics to record (relative names resolve in the node namespace)'
_FEED_HELP = (
    "of those, the ones to take from the composed process's record_feed instead of their "
    'own topic (ehs_launch sets them; empty: every topic from its own)'
)
_LOG_TIMES = ('stamp', 'receive')


def _plain_name(name: str, value: str) -> None:
    if '/' in value or value in ('.', '..'):
        raise FieldError(name, 'must be a plain folder name', value)


@dataclass(frozen=True)
class RecorderSettings(Params):
    """Parameters of the recorder node (``topics`` is declared separately)."""

    what: ClassVar[str] = 'recorder'

    bag_dir: str = param('bags', 'folder that receives one bag folder per run')
    bag_name: str = param(
        '', "bag folder name; '' = <scenario>_<controller>_<time>", rule=_plain_name
    )
    scenario: str = param('', 'scenario name (bag name and custom_data)')
    controller: str = param('', 'controller name (bag name and custom_data)')
    scenario_file: str = param('', 'scenario YAML, stored in the bag as text')
    params_file: str = param('', "the nodes' --params-file, stored as text")
    duration: float = param(
        0.0,
        "the run's length, stored as custom_data duration (0 = the plant node's duration "
        'parameter: a bag of a real-time run on a board needs it)',
        unit='s',
        ge=0.0,
        le=1e9,
    )
    repeat: str = param(
        '',
        "the command that repeats the run, stored in custom_data ('' = ehs_launch with "
        'the scenario and controller)',
    )
    compression: str = param('zstd', 'MCAP chunk compression', choices=tuple(COMPRESSIONS))
    chunk_size: int = param(1 << 20, 'uncompressed MCAP chunk size', unit='B', ge=1024, le=1 << 30)
    flush_period: float = param(
        1.0,
        'wall time between flushes to the OS (bounds a crash loss)',
        unit='s',
        ge=0.01,
        le=3600.0,
    )
    batch_period: float = param(
        0.01,
        'after a wake-up with messages, wait this long before taking more (messages queue in '
        'the reader, keep-all; fewer, larger batches cost less CPU per message); 0 = take at '
        'once',
        unit='s',
        ge=0.0,
        le=0.5,
    )
    log_time: str = param(
        'stamp',
        "bag log time: 'stamp' (header stamp, lockstep) or 'receive' (system time at reception)",
        choices=_LOG_TIMES,
    )
    drain_quiet: float = param(
        0.3, 'on stop: close once no message arrived for this long', unit='s', ge=0.0, le=60.0
    )
    drain_timeout: float = param(
        2.0, 'on stop: close after this long at most', unit='s', ge=0.0, le=60.0
    )

    def validate(self) -> None:
        if not self.bag_dir:
            raise FieldError('bag_dir', 'must not be empty', self.bag_dir)


SETTINGS = Settings(RecorderSettings)
TOPICS = Value('topics', list(DEFAULT_TOPICS), Spec(_TOPICS_HELP))
FEED_TOPICS = StringArray('feed_topics', _FEED_HELP)
#: Every parameter of the recorder, in declaration order (``--help`` lists the same).
RECORDER_PARAMETERS = NodeParameters(SETTINGS, TOPICS, FEED_TOPICS)


def check_topics(settings: RecorderSettings, topics: list[str], fed_topics: list[str]) -> None:
    """Check the declared ``topics`` and ``feed_topics``.

    Raises :class:`ParameterError` for a topic the recorder does not know, a fed topic that
    is not recorded, or fed topics with ``log_time`` 'receive'.
    """
    unknown = [t for t in topics if t not in TOPIC_TYPES]
    if unknown:
        raise ParameterError(
            f"parameter 'topics': unknown topic(s) {', '.join(unknown)} (the recorder "
            f'knows {", ".join(TOPIC_TYPES)})'
        )
    not_recorded = [t for t in fed_topics if t not in topics]
    if not_recorded:
        raise ParameterError(
            f"parameter 'feed_topics': {', '.join(not_recorded)} not among the recorded 'topics'"
        )
    if fed_topics and settings.log_time == 'receive':
        raise ParameterError(
            "parameter 'feed_topics': needs log_time 'stamp' (a fed message is received "
            'with its batch, up to 10 ms after it was published)'
        )
