# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""Fuzzed frame decoders: :func:`decode_sensor`, :func:`decode_command` and the claim
decoders (:func:`decode_driver_frame`, :func:`decode_board_frame`) never raise.

Their contract (``ehs_hardware.board.protocol``, ``ehs_hardware.board.claim``): the typed
frame or a :class:`Rejected`, whatever the bytes. Checked on random datagrams, on valid
frames with bytes flipped, inserted or cut (the CRC must refuse them), and on valid frames
whose bytes were changed and the CRC recomputed (what a buggy sender or a forged frame
looks like): such a frame either is refused or decodes to a frame that encodes back to the
same bytes (the flags byte aside, whose bits other than ARM the decoders ignore), so nothing
is made up or lost. Valid frames survive encode → decode unchanged.

Version 2 (MAC): random datagrams with and without a session; every frame of either side
survives encode → decode, and damaged, under another rig key or another session's key (a
replay), or without a session, is refused; a version-1 frame is refused by the version-2
decoders. ``EHS_FUZZ=thorough`` runs many more examples.
"""

from __future__ import annotations

import struct
from dataclasses import replace
from typing import Any

from fuzz_strategies import fuzz, mutated_bytes
from hypothesis import given
from hypothesis import strategies as st

from ehs_hardware.board.claim import (
    Claim,
    ClaimAccepted,
    ClaimRefused,
    Refusal,
    Release,
    decode_board_frame,
    decode_driver_frame,
    encode_accepted,
    encode_claim,
    encode_refused,
    encode_release,
)
from ehs_hardware.board.mac import FrameMac
from ehs_hardware.board.protocol import (
    CommandFrame,
    Fault,
    Rejected,
    SensorFrame,
    Status,
    crc32,
    decode_command,
    decode_sensor,
    encode_command,
    encode_sensor,
    seq_add,
    seq_diff,
)

U16 = st.integers(0, 2**16 - 1)
U32 = st.integers(0, 2**32 - 1)
U64 = st.integers(0, 2**64 - 1)
I32 = st.integers(-(2**31), 2**31 - 1)

SENSOR_FRAMES = st.builds(
    SensorFrame,
    boot_id=U32,
    seq=U32,
    board_time_us=U64,
    encoder_counts=I32,
    adc_a=I32,
    adc_b=I32,
    dac_applied=I32,
    rx_command_seq=U32,
    applied_seq=U32,
    switch_time_us=U64,
    status=st.integers(0, sum(Status)).map(Status),  # the bits beyond are reserved
    faults=st.integers(0, sum(Fault)).map(Fault),
    commands_accepted=U16,
    commands_rejected=U16,
)
COMMAND_FRAMES = st.builds(
    CommandFrame, boot_id=U32, seq=U32, answers_seq=U32, dac=I32, arm=st.booleans()
)


def _recrc(data: bytes) -> bytes:
    """``data`` with its last four bytes replaced by the CRC-32 of the rest."""
    return data[:-4] + struct.pack('<I', crc32(data[:-4]))


@fuzz(300)
@given(st.binary(max_size=200))
def test_random_datagrams_are_refused_never_raise(data: bytes):
    assert isinstance(decode_sensor(data), (SensorFrame, Rejected))
    assert isinstance(decode_command(data), (CommandFrame, Rejected))


@fuzz(200)
@given(SENSOR_FRAMES)
def test_a_valid_sensor_frame_survives_encode_and_decode(frame: SensorFrame):
    data = encode_sensor(frame)
    assert decode_sensor(data) == frame
    assert isinstance(decode_command(data), Rejected)


@fuzz(200)
@given(COMMAND_FRAMES)
def test_a_valid_command_frame_survives_encode_and_decode(frame: CommandFrame):
    data = encode_command(frame)
    assert decode_command(data) == frame
    assert isinstance(decode_sensor(data), Rejected)


@fuzz(200)
@given(st.data())
def test_a_damaged_sensor_frame_is_refused(data: st.DataObject):
    frame = data.draw(SENSOR_FRAMES)
    good = encode_sensor(frame)
    bad = data.draw(mutated_bytes(good))
    decoded = decode_sensor(bad)
    if bad == good:
        assert decoded == frame
    else:  # up to 4 flipped bits (CRC-32 has Hamming distance 5 at these lengths), a cut or
        # an insertion (length), an overwrite (passes with probability 2**-32)
        assert isinstance(decoded, Rejected), (bad.hex(), decoded)


@fuzz(200)
@given(st.data())
def test_a_damaged_command_frame_is_refused(data: st.DataObject):
    frame = data.draw(COMMAND_FRAMES)
    good = encode_command(frame)
    bad = data.draw(mutated_bytes(good))
    decoded = decode_command(bad)
    if bad == good:
        assert decoded == frame
    else:
        assert isinstance(decoded, Rejected), (bad.hex(), decoded)


@fuzz(300)
@given(st.data())
def test_a_frame_with_a_recomputed_crc_is_refused_or_encodes_back_to_its_bytes(
    data: st.DataObject,
):
    sensor = data.draw(st.booleans())
    good = (
        encode_sensor(data.draw(SENSOR_FRAMES))
        if sensor
        else encode_command(data.draw(COMMAND_FRAMES))
    )
    bad = data.draw(mutated_bytes(good))
    forged = _recrc(bad) if len(bad) >= 4 else bad
    decoded = decode_sensor(forged) if sensor else decode_command(forged)
    if isinstance(decoded, Rejected):
        return
    again = encode_sensor(decoded) if isinstance(decoded, SensorFrame) else encode_command(decoded)
    assert again == forged  # reserved bits set are refused, so nothing is ignored


@fuzz(300)
@given(U32, U32)
def test_sequence_distance_and_addition_are_inverse(a: int, b: int):
    d = seq_diff(a, b)
    assert -(2**31) <= d < 2**31
    assert seq_add(b, d) == a


# -- protocol version 2: MAC under the session key, claim frames under the rig key ----------

RIG = FrameMac(bytes(range(32)))
OTHER_RIG = FrameMac(bytes(range(1, 33)))
NONCES = st.binary(min_size=16, max_size=16)
SESSIONS = st.builds(lambda a, b: FrameMac.session(RIG.key, a, b), NONCES, NONCES)
U16_ = st.integers(0, 2**16 - 1)
SENSOR_V2_FRAMES = st.builds(
    replace,
    SENSOR_FRAMES,
    claims_refused=U16_,
    unauthenticated=U16_,
    intruder_ip=st.binary(min_size=4, max_size=4),
    intruder_port=U16_,
)
DRIVER_FRAMES = st.one_of(
    st.builds(Claim, NONCES),
    st.builds(Release, U32, U32),
)
BOARD_FRAMES = st.one_of(
    st.builds(ClaimAccepted, U32, NONCES, NONCES),
    st.builds(
        ClaimRefused,
        U32,
        st.binary(min_size=4, max_size=4),
        U16_,
        st.integers(0, 7).map(Refusal),
        NONCES,
    ),
)
DRIVER_TYPES = (Claim, Release, CommandFrame, Rejected)
BOARD_TYPES = (SensorFrame, ClaimAccepted, ClaimRefused, Rejected)


def _encode_driver(frame: Any, session: FrameMac) -> bytes:
    if isinstance(frame, Claim):
        return encode_claim(frame, RIG)
    if isinstance(frame, Release):
        return encode_release(frame, session)
    return encode_command(frame, session)


def _encode_board(frame: Any, session: FrameMac) -> bytes:
    if isinstance(frame, ClaimAccepted):
        return encode_accepted(frame, RIG)
    if isinstance(frame, ClaimRefused):
        return encode_refused(frame, RIG)
    return encode_sensor(frame, session)


@fuzz(300)
@given(st.binary(max_size=200), SESSIONS, st.booleans())
def test_v2_random_datagrams_are_refused_never_raise(data: bytes, session, with_session):
    key = session if with_session else None
    assert isinstance(decode_sensor(data, auth=session), (SensorFrame, Rejected))
    assert isinstance(decode_command(data, auth=session), (CommandFrame, Rejected))
    assert isinstance(decode_driver_frame(data, RIG, key), DRIVER_TYPES)
    assert isinstance(decode_board_frame(data, RIG, key), BOARD_TYPES)


@fuzz(200)
@given(st.data(), SESSIONS)
def test_v2_valid_frames_survive_and_damaged_or_foreign_ones_are_refused(data, session):
    to_board = data.draw(st.booleans())
    if to_board:
        frame = data.draw(st.one_of(DRIVER_FRAMES, COMMAND_FRAMES))
        good = _encode_driver(frame, session)
        decode = decode_driver_frame
    else:
        frame = data.draw(st.one_of(BOARD_FRAMES, SENSOR_V2_FRAMES))
        good = _encode_board(frame, session)
        decode = decode_board_frame
    assert decode(good, RIG, session) == frame
    bad = data.draw(mutated_bytes(good))
    if bad != good:
        assert isinstance(decode(bad, RIG, session), Rejected)
    # The same bytes under another rig key or another session (a replay) are refused: the
    # claim frames carry the rig key's MAC, the others the session's.
    other = data.draw(SESSIONS.filter(lambda s: s.key != session.key))
    rig_frame = isinstance(frame, (Claim, ClaimAccepted, ClaimRefused))
    assert isinstance(decode(good, OTHER_RIG if rig_frame else RIG, other), Rejected)
    if not rig_frame:
        assert isinstance(decode(good, RIG, None), Rejected)


@fuzz(200)
@given(st.one_of(SENSOR_FRAMES, COMMAND_FRAMES), SESSIONS)
def test_a_v1_frame_is_refused_by_the_v2_decoders(frame, session):
    if isinstance(frame, SensorFrame):
        data = encode_sensor(frame)
        assert isinstance(decode_sensor(data, auth=session), Rejected)
        assert isinstance(decode_board_frame(data, RIG, session), Rejected)
    else:
        data = encode_command(frame)
        assert isinstance(decode_command(data, auth=session), Rejected)
        assert isinstance(decode_driver_frame(data, RIG, session), Rejected)
