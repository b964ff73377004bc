# Copyright 2026 The ehs_ppc Authors
# SPDX-License-Identifier: Apache-2.0
"""The Foxglove side of the live view: its channels, its WebSocket server, its log times.

:class:`ViewServer` holds one ``foxglove-sdk`` channel per topic of the contract
(:func:`ehs_bringup.live_view.channel_specs`: ``cdr`` messages with ``ros2msg`` schemas, as in
the bags) and the server that advertises them; :meth:`ViewServer.forwarder` sends a message
at its log time (the recorder's: the header stamp, and for ``/diagnostics`` and ``setpoint``
the newest sample time seen), and :meth:`ViewServer.ticked` tells the clients that sample
time (the ``time`` capability). The SDK calls :class:`ServerListener` on its own threads;
it hands every event to a :class:`ClientHandler` (:class:`ehs_bringup.live_view_core.LiveView`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ClientChannel, ServerListener

from ehs_bringup.live_view import channel_specs
from ehs_bringup.live_view_settings import LiveViewSettings
from ehs_runtime import contract
from ehs_runtime.errors import ParameterError
from ehs_runtime.timebase import NS_PER_S
from ehs_workbench.bag.format import MESSAGE_ENCODING, SCHEMA_ENCODING

__all__ = ['SETPOINT', 'UNSTAMPED', 'ClientHandler', 'ViewServer']

_STAMP_LE = struct.Struct('<4xiI').unpack_from  # encapsulation, stamp.sec, stamp.nanosec
_STAMP_BE = struct.Struct('>4xiI').unpack_from
#: The topics whose messages carry no sample time (log time: the newest one seen).
UNSTAMPED = (contract.resolve(contract.TOPIC_SETPOINT), contract.TOPIC_DIAGNOSTICS)
#: The only topic clients may publish on (absolute name).
SETPOINT = contract.resolve(contract.TOPIC_SETPOINT)
_TIME_PERIOD_NS = 50_000_000  # the server tells the clients the sample time at 20 Hz


class ClientHandler(Protocol):
    """What the clients' requests go to (called on the SDK's threads)."""

    def client_subscribed(self, topic: str, change: int) -> None: ...

    def client_message(self, topic: str, encoding: str, data: bytes) -> None: ...

    def client_get_parameters(self, names: Sequence[str]) -> list[foxglove.Parameter]: ...

    def client_set_parameters(
        self, parameters: Sequence[foxglove.Parameter]
    ) -> list[foxglove.Parameter]: ...


class _Listener(ServerListener):
    """The SDK's server listener: runs on the SDK's threads, hands everything to the view."""

    def __init__(self, handler: ClientHandler) -> None:
        self._handler = handler
        self._client_channels: dict[tuple[int, int], tuple[str, str]] = {}

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self._handler.client_subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self._handler.client_subscribed(channel.topic, -1)

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self._client_channels[(client.id, channel.id)] = (channel.topic, channel.encoding)

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        topic, encoding = self._client_channels.get((client.id, client_channel_id), ('', ''))
        self._handler.client_message(topic, encoding, bytes(data))

    def on_get_parameters(
        self, client: Client, param_names: list[str], request_id: str | None = None
    ) -> list[foxglove.Parameter]:
        return self._handler.client_get_parameters(param_names)

    def on_set_parameters(
        self,
        client: Client,
        parameters: list[foxglove.Parameter],
        request_id: str | None = None,
    ) -> list[foxglove.Parameter]:
        return self._handler.client_set_parameters(parameters)


class ViewServer:
    """The channels (created at once) and the WebSocket server (:meth:`start`).

    ``counts``: messages forwarded, ticks that forwarded some; ``newest``: the newest sample
    time seen [ns], in a one-element list that the forwarders update.
    """

    def __init__(self) -> None:
        self.counts = [0, 0]
        self.newest = [0]
        self._next_time_ns = 0
        self.stopped = False
        self.context = foxglove.Context()
        #: absolute topic -> (channel, message type)
        self.channels: dict[str, tuple[Any, str]] = {}
        for topic, msgtype, text in channel_specs():
            channel = foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=msgtype, encoding=SCHEMA_ENCODING, data=text.encode()),
                message_encoding=MESSAGE_ENCODING,
                context=self.context,
            )
            self.channels[topic] = (channel, msgtype)
        self.server: Any = None

    def start(self, settings: LiveViewSettings, handler: ClientHandler, control: bool) -> None:
        """Serve on ``settings.host:port``, with client publish and parameters if ``control``.

        Raises :class:`ParameterError` when the SDK cannot serve there.
        """
        capabilities = [Capability.Time]
        encodings = None
        if control:
            capabilities += [Capability.ClientPublish, Capability.Parameters]
            encodings = [MESSAGE_ENCODING, 'json']
        try:
            self.server = foxglove.start_server(
                name='ehs_ppc',
                host=settings.host,
                port=settings.port,
                capabilities=capabilities,
                server_listener=_Listener(handler),
                supported_encodings=encodings,
                context=self.context,
            )
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise ParameterError(
                f'live view: cannot serve on {settings.host}:{settings.port}: '
                f'{" ".join(str(exc).split())}'
            ) from None

    @property
    def port(self) -> Any:
        """The port served (0 once stopped)."""
        return 0 if self.stopped else self.server.port

    def forwarder(self, topic: str, log: Callable[..., None]) -> Callable[[bytes], None]:
        """The function that sends one message of ``topic`` to the clients, at its log time."""
        newest = self.newest
        if topic in UNSTAMPED:
            return lambda data: log(data, newest[0])

        def forward(data: bytes) -> None:
            sec, nsec = _STAMP_LE(data) if data[1] == 1 else _STAMP_BE(data)
            t_ns = sec * NS_PER_S + nsec
            if t_ns > newest[0]:
                newest[0] = t_ns
            log(data, t_ns)

        return forward

    def ticked(self, forwarded: int, now: int) -> None:
        """Count a tick's ``forwarded`` messages; tell the clients the sample time (20 Hz)."""
        if forwarded:
            self.counts[0] += forwarded
            self.counts[1] += 1
        if now >= self._next_time_ns and self.newest[0]:
            self._next_time_ns = now + _TIME_PERIOD_NS
            self.server.broadcast_time(self.newest[0])

    def publish_status(self, what: str) -> None:
        """Tell the clients ``what`` went wrong (a Foxglove status message, level error)."""
        self.server.publish_status(what, foxglove.StatusLevel.Error)

    def stop(self) -> None:
        """Stop the server: the clients are disconnected (idempotent)."""
        if not self.stopped:
            self.stopped = True
            self.server.stop()
