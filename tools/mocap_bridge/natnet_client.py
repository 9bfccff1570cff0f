"""A pure-Python NatNet client: the connection to Motive (or its emulator) and nothing else.

As the NatNet SDK's clients do it (``PythonClient/NatNetClient.py``): a command socket on an ephemeral port sends
NAT_CONNECT to the server's command port (1510) and gets NAT_SERVERINFO back: the application, its NatNet stream
version, the host clock frequency, the data port and whether it streams multicast (and to which group). Multicast:
a data socket bound to the data port joins the group on ``interface``. Unicast: frames arrive on the command socket
(the address the connect came from), kept alive by NAT_KEEPALIVE every ``keepalive_s``. Then NAT_REQUEST_MODELDEF
names the rigid bodies; it is asked again when a frame says the tracked models changed.

``poll(timeout_s)`` returns the frames that arrived, each with its receive time (``time.time_ns()`` right after the
datagram was read). What the client does on its own: re-sends NAT_CONNECT every ``retry_s`` until the server
answers and whenever frames stop for ``retry_s`` (a restarted Motive answers the next one); after
``resync_after`` frames in a row that do not decode at the announced version it asks "Bitstream" (the SDK's
``refresh_configuration``) and connects again, so a stream whose version changed is followed. ``version`` forces a
stream version (a multicast stream whose command port is not reachable).
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass, field

from interfaces.natnet import (
    DEFAULT_COMMAND_PORT,
    NAT_ECHORESPONSE,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_MODELDEF,
    NAT_REQUEST,
    NAT_REQUEST_MODELDEF,
    NAT_RESPONSE,
    NAT_SERVERINFO,
    NatNetError,
    Version,
    check_supported,
    parse_version,
    version_text,
)
from interfaces.natnet.frame import FrameOfData, decode_frame
from interfaces.natnet.messages import (
    ServerInfo,
    decode_model_definitions,
    decode_server_info,
    encode_connect,
    pack_message,
    unpack_message,
)

MAX_DATAGRAMS_PER_POLL = 2000
RECV_BUFFER_BYTES = 1 << 20
"""Socket receive buffer asked for (the SDK's PacketClient asks 1 MB): a burst of frames is not dropped."""


@dataclass
class ClientCounters:
    datagrams: int = 0
    frames: int = 0
    decode_errors: dict[str, int] = field(default_factory=dict)
    connects_sent: int = 0
    server_infos: int = 0
    model_definitions: int = 0
    resyncs: int = 0
    last_error: str | None = None

    def as_dict(self) -> dict:
        return {"datagrams": self.datagrams, "frames": self.frames, "decode_errors": dict(self.decode_errors),
                "connects_sent": self.connects_sent, "server_infos": self.server_infos,
                "model_definitions": self.model_definitions, "resyncs": self.resyncs}


class NatNetClient:
    """One NatNet connection (module docstring). Context manager."""

    def __init__(
        self,
        server: str = "127.0.0.1",
        command_port: int = DEFAULT_COMMAND_PORT,
        *,
        interface: str = "0.0.0.0",
        multicast: bool | None = None,
        multicast_address: str | None = None,
        data_port: int | None = None,
        version: Version | None = None,
        retry_s: float = 1.0,
        keepalive_s: float = 0.5,
        resync_after: int = 10,
    ) -> None:
        """``multicast``/``multicast_address``/``data_port``: override what the server info says (None: take it)."""
        if version is not None:
            check_supported(version)
        self.server_address = (socket.gethostbyname(server), command_port)
        self.interface = interface
        self._multicast_override = multicast
        self._group_override = multicast_address
        self._port_override = data_port
        self.forced_version = version
        self.retry_s = retry_s
        self.keepalive_s = keepalive_s
        self.resync_after = resync_after
        self.info: ServerInfo | None = None
        self.names: dict[int, str] = {}
        """Rigid-body streaming id -> name, from the newest NAT_MODELDEF."""
        self.counters = ClientCounters()
        self._bad_in_a_row = 0
        self._bitstream: Version | None = None
        """The version a "Bitstream" request answered: it wins over the server info's (which may not follow a
        bitstream change)."""
        self._t_connect = 0.0
        self._t_keepalive = 0.0
        self._t_modeldef = 0.0
        self._t_last_frame: float | None = None
        self._data: socket.socket | None = None
        self._data_key: tuple[str, int] | None = None
        self._cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._cmd.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
        bind_ip = "" if interface == "0.0.0.0" else interface
        self._cmd.bind((bind_ip, 0))
        if version is not None and multicast and data_port:
            self._open_data(multicast_address or "239.255.42.99", data_port)
        self.send_connect()

    # --- state ---------------------------------------------------------------------------------------------------

    @property
    def version(self) -> Version | None:
        """The stream version frames are decoded with (forced, or from the server info)."""
        if self.forced_version is not None:
            return self.forced_version
        if self.info is None:
            return None
        return self._bitstream or self.info.natnet_version

    @property
    def multicast(self) -> bool:
        if self._multicast_override is not None:
            return self._multicast_override
        return bool(self.info and self.info.multicast)

    def describe(self) -> str:
        """"Motive 3.1.0.0, NatNet 4.1, unicast" (or what is known so far)."""
        if self.info is None:
            return "no server info"
        v = self.version
        mode = (f"multicast {self.info.multicast_address}:{self.info.data_port}" if self.multicast else "unicast")
        return (f"{self.info.app_name} {'.'.join(map(str, self.info.app_version))}, "
                f"NatNet {version_text(v) if v else '?'}, {mode}")

    # --- sending -------------------------------------------------------------------------------------------------

    def _send(self, datagram: bytes) -> None:
        try:
            self._cmd.sendto(datagram, self.server_address)
        except OSError as exc:  # no route yet, or the server host went away: the retry timer tries again
            self.counters.last_error = str(exc)

    def send_connect(self) -> None:
        self._send(encode_connect())
        self.counters.connects_sent += 1
        self._t_connect = time.monotonic()

    def request_model_definitions(self) -> None:
        self._send(pack_message(NAT_REQUEST_MODELDEF))
        self._t_modeldef = time.monotonic()

    def request(self, command: str) -> None:
        self._send(pack_message(NAT_REQUEST, command.encode("utf-8") + b"\0"))

    # --- receiving -----------------------------------------------------------------------------------------------

    def _open_data(self, group: str, port: int) -> None:
        if self._data_key == (group, port):
            return
        if self._data is not None:
            self._data.close()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
        s.bind(("", port))
        s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                     socket.inet_aton(group) + socket.inet_aton(self.interface))
        self._data, self._data_key = s, (group, port)

    def _on_server_info(self, payload) -> None:
        info = decode_server_info(payload)
        self.counters.server_infos += 1
        if self.forced_version is None:
            check_supported(info.natnet_version)
        self.info = info
        if self.multicast:
            group = self._group_override or info.multicast_address or "239.255.42.99"
            port = self._port_override or info.data_port
            if not port:
                raise NatNetError("serverinfo", "the server info gives no data port (pass the data port)")
            self._open_data(group, port)
        self.request_model_definitions()

    def _on_response(self, payload) -> None:
        raw = bytes(payload)
        text = raw.split(b"\0", 1)[0].decode("utf-8", "replace")
        if text.startswith("Bitstream,") and self.info is not None and self.forced_version is None:
            v = parse_version(text.split(",", 1)[1])
            check_supported(v)
            self._bitstream = v

    def _handle(self, data: bytes, t_receive_ns: int, frames: list[tuple[FrameOfData, int]]) -> None:
        self.counters.datagrams += 1
        message_id, payload = unpack_message(data)
        if message_id == NAT_FRAMEOFDATA:
            v = self.version
            if v is None:
                return  # no server info yet: the version is unknown
            frame = decode_frame(payload, v)
            self._bad_in_a_row = 0
            self.counters.frames += 1
            self._t_last_frame = time.monotonic()
            if frame.models_changed:
                self.request_model_definitions()
            frames.append((frame, t_receive_ns))
        elif message_id == NAT_SERVERINFO:
            self._on_server_info(payload)
        elif message_id == NAT_MODELDEF and self.version is not None:
            self.names = {b.id: b.name for b in decode_model_definitions(payload, self.version)}
            self.counters.model_definitions += 1
        elif message_id == NAT_RESPONSE:
            self._on_response(payload)
        elif message_id == NAT_ECHORESPONSE:
            pass  # clock sync is not used: the stamps come from Motive's own latency figures

    def _count_error(self, exc: NatNetError) -> None:
        self.counters.decode_errors[exc.reason] = self.counters.decode_errors.get(exc.reason, 0) + 1
        self.counters.last_error = str(exc)
        self._bad_in_a_row += 1
        if exc.reason != "version" and self._bad_in_a_row >= self.resync_after:
            # frames that do not parse at the announced version: ask the server what it streams now
            self._bad_in_a_row = 0
            self.counters.resyncs += 1
            self._bitstream = None
            self.request("Bitstream")
            self.send_connect()

    def _timers(self) -> None:
        now = time.monotonic()
        silent = self._t_last_frame is None or now - self._t_last_frame >= self.retry_s
        if silent and now - self._t_connect >= self.retry_s:
            self.send_connect()
        if self.info is not None and not self.names and now - self._t_modeldef >= self.retry_s:
            self.request_model_definitions()
        if not self.multicast and self.info is not None and now - self._t_keepalive >= self.keepalive_s:
            self._send(pack_message(NAT_KEEPALIVE))
            self._t_keepalive = now

    def poll(self, timeout_s: float = 0.05) -> list[tuple[FrameOfData, int]]:
        """Frames that arrive within ``timeout_s`` (returns as soon as one or more arrived). Raises
        ``NatNetError("version", ...)`` for a server whose stream version is not supported."""
        self._timers()
        frames: list[tuple[FrameOfData, int]] = []
        sockets = [self._cmd] + ([self._data] if self._data is not None else [])
        readable, _, _ = select.select(sockets, [], [], max(0.0, timeout_s))
        budget = MAX_DATAGRAMS_PER_POLL
        while readable and budget > 0:
            budget -= len(readable)
            for s in readable:
                try:
                    data = s.recv(65535)
                except OSError as exc:  # ICMP port unreachable from a stopped unicast server
                    self.counters.last_error = str(exc)
                    continue
                t_receive = time.time_ns()
                try:
                    self._handle(data, t_receive, frames)
                except NatNetError as exc:
                    if exc.reason == "version":
                        raise
                    self._count_error(exc)
            readable, _, _ = select.select(sockets, [], [], 0.0)
        return frames

    def close(self) -> None:
        if self._data is not None:
            self._data.close()
            self._data = None
        self._cmd.close()

    def __enter__(self) -> NatNetClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
