# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Locate and read the YAML files that packages install to ``share/<pkg>/config``.

The same lookup works for a colcon install (``install/<pkg>/share/<pkg>``), a pip install
into a venv (``<venv>/share/<pkg>``, where pip puts ``data_files``) and a source checkout or
editable install (``<pkg>/config`` beside the Python package, since ``pip install -e``
installs no data_files).
"""

from __future__ import annotations

import copy
import functools
import importlib.util
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from ehs_runtime.errors import ConfigError, ParameterError
from ehs_runtime.model import DerivedOverflowError, ModelParams

__all__ = [
    'config_dir',
    'config_path',
    'default_period',
    'load_model',
    'load_yaml',
    'section',
]


def _candidates(package: str) -> list[Path]:
    out: list[Path] = []
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin is not None:
        pkg_dir = Path(spec.origin).resolve().parent
        # Source tree or editable install: <repo>/<pkg>/<pkg>/__init__.py -> <repo>/<pkg>/config
        out.append(pkg_dir.parent / 'config')
        # Installed: <prefix>/lib/pythonX.Y/site-packages/<pkg> -> <prefix>/share/<pkg>/config
        for parent in pkg_dir.parents:
            if parent.name == 'lib':
                out.append(parent.parent / 'share' / package / 'config')
                break
    out.append(Path(sys.prefix) / 'share' / package / 'config')
    try:
        from ament_index_python.packages import get_package_share_directory

        out.append(Path(get_package_share_directory(package)) / 'config')
    except Exception:  # noqa: BLE001 - ament index absent or package not registered
        pass
    return out


def config_dir(package: str) -> Path:
    """The ``config`` folder of an ehs_ppc package, wherever it was installed."""
    for candidate in _candidates(package):
        if candidate.is_dir():
            return candidate
    raise ConfigError(f'no config folder found for package {package!r}')


def config_path(package: str, name: str) -> Path:
    """Path of ``config/<name>`` of ``package`` (``name`` may contain sub-folders)."""
    for candidate in _candidates(package):
        path = candidate / name
        if path.is_file():
            return path
    raise ConfigError(f'config file {name!r} of package {package!r} not found')


#: The largest YAML file read [bytes]: the shipped ones are a few KiB; a bigger file is a
#: mistake (a bag, a log), refused before it is parsed.
MAX_YAML_BYTES = 1 << 20


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; anything else is a one-line :class:`ConfigError` naming ``path``.

    Refused: a missing or unreadable file, one over :data:`MAX_YAML_BYTES`, bytes that are not
    UTF-8 text (a binary file), invalid or too deeply nested YAML, a non-mapping document.
    An empty file is an empty mapping. The text's parse is kept (by content, so an edited
    file is parsed again) and each call returns its own copy: a campaign builds thousands of
    runs from the same few files.
    """
    try:
        with open(path, 'rb') as stream:
            raw = stream.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f'cannot read {path}: {exc.strerror or exc}') from exc
    if len(raw) > MAX_YAML_BYTES:
        raise ConfigError(f'{path} is larger than {MAX_YAML_BYTES} bytes: not a settings file')
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        message = f'{path} is not UTF-8 text (byte {exc.start}): not a YAML file'
        raise ConfigError(message) from None
    try:
        data = copy.deepcopy(_parse(text))
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path} is not valid YAML: {" ".join(str(exc).split())}') from None
    except RecursionError:
        raise ConfigError(f'{path} is not valid YAML: nested too deeply') from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path} must hold a mapping at the top level')
    return data


@functools.lru_cache(maxsize=64)
def _parse(text: str) -> Any:
    """The YAML document of ``text`` (kept: callers get a deep copy)."""
    return yaml.safe_load(text)


def section(data: Mapping[str, Any], key: str, path: str | Path = '<yaml>') -> dict[str, Any]:
    """``data[key]`` as a dict ({} when absent); anything but a mapping is a ConfigError."""
    value = data.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f'{path}: section {key!r} must be a mapping')
    return dict(value)


def load_model(path: str | Path | None = None) -> ModelParams:
    """The nominal model (Table 1) from ``ehs_runtime/config/model.yaml`` or ``path``.

    Refused with a :class:`ParameterError`, besides what the fields refuse: values whose
    derived coefficients (``b_over_j`` …) overflow (:class:`DerivedOverflowError`).
    """
    path = config_path('ehs_runtime', 'model.yaml') if path is None else Path(path)
    values = section(load_yaml(path), 'model', path)
    try:
        return ModelParams.from_mapping(values)
    except DerivedOverflowError as exc:
        raise ParameterError(f'{path}: {exc}') from None


def default_period() -> float:
    """The control period T [s] every node defaults to (``loop.period`` of
    ``ehs_runtime/config/loop.yaml``)."""
    path = config_path('ehs_runtime', 'loop.yaml')
    return float(section(load_yaml(path), 'loop', path)['period'])
