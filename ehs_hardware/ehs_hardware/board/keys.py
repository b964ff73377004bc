# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The rig's shared key file (protocol version 2, docs/hardware.md §1.10).

A key file holds the 32-byte key as 64 hexadecimal digits on one line. Both ends read the
same file: the board (``ehs_board_emulator --key-file PATH``) and the driver
(``key_file``). A missing file is an error, never a new key (a typo must not make one);
a file that group or others may access is refused. :func:`write_new_key` makes a fresh
random key (:mod:`secrets`) in a new file of mode 0600.
"""

from __future__ import annotations

import os
import secrets
import stat
import tempfile
from pathlib import Path

from ehs_hardware.board.mac import KEY_SIZE
from ehs_runtime.errors import ConfigError

__all__ = ['KeyFileError', 'load_key', 'new_temporary_key', 'write_new_key']

#: A key file longer than this is not a key file.
_MAX_BYTES = 1024


class KeyFileError(ConfigError):
    """A key file that is missing, unreadable, open to others or not a key."""


def load_key(path: str | Path) -> bytes:
    """The key in the key file ``path``; :class:`KeyFileError` (one line) otherwise."""
    p = Path(path)
    hint = f'(make one with: ehs_board_emulator --key-file {p} --new-key)'
    try:
        info = p.stat()
    except FileNotFoundError:
        raise KeyFileError(f'key file {p} not found {hint}') from None
    except OSError as exc:
        raise KeyFileError(f'key file {p}: {exc.strerror}') from None
    if not stat.S_ISREG(info.st_mode):
        raise KeyFileError(f'key file {p} is not a file')
    mode = stat.S_IMODE(info.st_mode)
    if mode & 0o077:
        raise KeyFileError(
            f'key file {p} is open to group or others (mode {mode:04o}): chmod 600 {p}'
        )
    try:
        with open(p, 'rb') as stream:
            raw = stream.read(_MAX_BYTES + 1)
    except OSError as exc:
        raise KeyFileError(f'key file {p}: {exc.strerror}') from None
    text = raw.decode('ascii', errors='replace').strip()
    if len(raw) > _MAX_BYTES or len(text) != 2 * KEY_SIZE:
        raise KeyFileError(f'key file {p} must hold {2 * KEY_SIZE} hexadecimal digits')
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise KeyFileError(f'key file {p} must hold {2 * KEY_SIZE} hexadecimal digits') from None


def _write(fd: int) -> None:
    with os.fdopen(fd, 'w', encoding='ascii') as stream:
        stream.write(secrets.token_hex(KEY_SIZE) + '\n')


def write_new_key(path: str | Path) -> Path:
    """A fresh random key in the new file ``path`` (mode 0600); an existing file is never
    overwritten (:class:`KeyFileError`)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(f'key file {p} exists already: remove it to make a new key') from None
    except OSError as exc:
        raise KeyFileError(f'cannot create key file {p}: {exc.strerror}') from None
    os.fchmod(fd, 0o600)  # whatever the umask
    _write(fd)
    return p


def new_temporary_key(prefix: str = 'ehs_board_') -> Path:
    """A fresh random key in a new temporary file (mode 0600); the caller removes it."""
    fd, name = tempfile.mkstemp(prefix=prefix, suffix='.key')
    os.fchmod(fd, 0o600)
    _write(fd)
    return Path(name)
