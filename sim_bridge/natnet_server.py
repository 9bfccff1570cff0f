"""A NatNet server as OptiTrack Motive is one, over real UDP: the mocap bridge is tested against it with no hardware.

``NatNetServer`` binds the command port and answers on a thread of its own, as Motive does:

- NAT_CONNECT -> NAT_SERVERINFO (application "Motive", its NatNet version, clock frequency, data port, multicast
  flag and group); a unicast client is remembered and streamed to until it has been silent for
  ``client_timeout_s`` (NAT_KEEPALIVE or any command refreshes it);
- NAT_REQUEST_MODELDEF -> NAT_MODELDEF (the rigid bodies' names and streaming ids);
- NAT_ECHOREQUEST -> NAT_ECHORESPONSE (the server clock at arrival);
- NAT_REQUEST "Bitstream" -> NAT_RESPONSE "Bitstream,4.1"; "Bitstream,3.1" switches the stream version (unicast,
  as the SDK's ``set_nat_net_version`` asks it) -> NAT_RESPONSE int32 0, 1 if refused; any other request ->
  NAT_UNRECOGNIZED_REQUEST.

``send_frame(frame)`` streams one NAT_FRAMEOFDATA from the data socket: to the multicast group and data port, or to
each live unicast client at the address its NAT_CONNECT came from (the SDK's unicast client reads frames on its
command socket). Test faults: ``loss`` (a seeded fraction of frames not sent), ``reorder`` (every other frame held
back and sent after the next one), ``announce_version`` (a server info that lies about the stream version).

``NatNetMocapEmulator`` is the simulated vehicle's mocap as Motive streams it (``[mocap] transport = "natnet"``):
``MocapSampler`` (rate, latency, noise, dropouts, occlusions, jumps; sim_bridge/mocap_emulator.py) then one frame per
published sample: frame number = the sample's seq (the lockstep ``lk_pose_seq``), the pose in Motive's axes
(``MocapFrame(frame)``, float32 on the wire), mid-exposure = ``t_capture_ns`` and transmit = ``t_publish_ns`` in
host clock ticks, the tracking-valid flag = tracked.
"""

from __future__ import annotations

import logging
import random
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable, Sequence

from interfaces.frames import MocapFrame, Quat, Vec3
from interfaces.natnet import (
    DEFAULT_MULTICAST_ADDRESS,
    NAT_CONNECT,
    NAT_ECHOREQUEST,
    NAT_KEEPALIVE,
    NAT_REQUEST,
    NAT_REQUEST_MODELDEF,
    NAT_RESPONSE,
    NAT_UNRECOGNIZED_REQUEST,
    RB_TRACKING_VALID,
    NatNetError,
    Version,
    check_supported,
    parse_version,
    version_text,
)
from interfaces.natnet.frame import FrameOfData, RigidBodyData, encode_frame
from interfaces.natnet.messages import (
    RigidBodyDescription,
    ServerInfo,
    encode_echo_response,
    encode_model_definitions,
    encode_server_info,
    pack_message,
    unpack_message,
)
from interfaces.pose_wire import PoseSample

log = logging.getLogger("sim_bridge.natnet")

MOTIVE_VERSION: Version = (3, 1, 0, 0)
"""Application version reported in the server info (Motive 3.1 streams NatNet 4.1)."""


class NatNetServer:
    """Motive's side of NatNet (module docstring). Context manager; ``close()`` stops the command thread."""

    def __init__(
        self,
        bodies: Sequence[RigidBodyDescription],
        *,
        host: str = "127.0.0.1",
        command_port: int = 0,
        data_port: int = 0,
        multicast: bool = False,
        multicast_address: str = DEFAULT_MULTICAST_ADDRESS,
        version: Version = (4, 1, 0, 0),
        clock_frequency_hz: int = 10_000_000,
        clock_ticks: Callable[[], int] | None = None,
        client_timeout_s: float = 5.0,
        loss: float = 0.0,
        reorder: bool = False,
        seed: int = 0,
        announce_version: Version | None = None,
    ) -> None:
        """``command_port``/``data_port`` 0 pick free ports (read them back from the attributes). In multicast the
        data port is the group's destination port; in unicast frames leave from a socket of their own.
        ``clock_ticks`` is the host clock (default: monotonic time in ``clock_frequency_hz`` ticks)."""
        if announce_version is None:
            check_supported(version)
        self.bodies = list(bodies)
        self.host = host
        self.multicast = multicast
        self.multicast_address = multicast_address
        self.version = version
        self.announce_version = announce_version
        self.clock_frequency_hz = int(clock_frequency_hz)
        self._ticks = clock_ticks or (lambda: time.monotonic_ns() * self.clock_frequency_hz // 1_000_000_000)
        self.client_timeout_s = client_timeout_s
        self.loss = loss
        self.reorder = reorder
        self._rng = random.Random(seed)
        self._held: bytes | None = None
        self._lock = threading.Lock()
        self._clients: dict[tuple[str, int], float] = {}
        self.counters = {"commands": 0, "connects": 0, "model_definitions": 0, "frames": 0, "sent": 0, "lost": 0,
                         "bad_commands": 0}
        self._cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._cmd.bind((host, command_port))
            self._cmd.settimeout(0.05)
            if multicast:
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(host))
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
                self._data.bind((host, 0))
                self.data_port = data_port or _free_udp_port(host)
            else:
                self._data.bind((host, data_port))
                self.data_port = self._data.getsockname()[1]
        except OSError:
            self._cmd.close()
            self._data.close()
            raise
        self.command_port = self._cmd.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="natnet-server", daemon=True)
        self._thread.start()

    # --- command channel (its own thread) ------------------------------------------------------------------------

    def server_info(self) -> ServerInfo:
        return ServerInfo("Motive", MOTIVE_VERSION, self.announce_version or self.version, self.clock_frequency_hz,
                          self.data_port, self.multicast, self.multicast_address)

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._cmd.recvfrom(65535)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                reply = self._answer(data, addr)
            except NatNetError as exc:
                self.counters["bad_commands"] += 1
                log.debug("bad command from %s: %s", addr, exc)
                continue
            if reply is not None:
                try:
                    self._cmd.sendto(reply, addr)
                except OSError:
                    return

    def _answer(self, data: bytes, addr: tuple[str, int]) -> bytes | None:
        message_id, payload = unpack_message(data)
        self.counters["commands"] += 1
        now = time.monotonic()
        with self._lock:
            if message_id == NAT_CONNECT or addr in self._clients:
                self._clients[addr] = now
        if message_id == NAT_CONNECT:
            self.counters["connects"] += 1
            return encode_server_info(self.server_info())
        if message_id == NAT_KEEPALIVE:
            return None
        if message_id == NAT_REQUEST_MODELDEF:
            self.counters["model_definitions"] += 1
            return encode_model_definitions(self.bodies, self.version)
        if message_id == NAT_ECHOREQUEST:
            (stamp,) = struct.unpack_from("<Q", bytes(payload).ljust(8, b"\0"))
            return encode_echo_response(stamp, self._ticks())
        if message_id == NAT_REQUEST:
            return self._request(bytes(payload).split(b"\0", 1)[0].decode("utf-8", "replace"))
        return pack_message(NAT_UNRECOGNIZED_REQUEST)

    def _request(self, text: str) -> bytes:
        if text == "Bitstream":
            return pack_message(NAT_RESPONSE, f"Bitstream,{version_text(self.version)}".encode() + b"\0")
        if text.startswith("Bitstream,"):
            try:
                wanted = parse_version(text.split(",", 1)[1])
                check_supported(wanted)
            except (ValueError, NatNetError):
                return pack_message(NAT_RESPONSE, struct.pack("<i", 1))
            if self.multicast:  # Motive changes the bitstream for unicast clients only
                return pack_message(NAT_RESPONSE, struct.pack("<i", 1))
            self.version = wanted
            return pack_message(NAT_RESPONSE, struct.pack("<i", 0))
        return pack_message(NAT_UNRECOGNIZED_REQUEST)

    def clients(self) -> list[tuple[str, int]]:
        """Unicast clients heard from within ``client_timeout_s``."""
        now = time.monotonic()
        with self._lock:
            for addr in [a for a, t in self._clients.items() if now - t > self.client_timeout_s]:
                del self._clients[addr]
            return list(self._clients)

    def wait_for_client(self, timeout_s: float) -> bool:
        """Block until a client has sent NAT_CONNECT (either mode; wall clock); False on timeout."""
        deadline = time.monotonic() + timeout_s
        while self.counters["connects"] == 0:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.002)
        return True

    # --- data ----------------------------------------------------------------------------------------------------

    def ticks(self, t_ns: int) -> int:
        """Host clock ticks of a time in nanoseconds (exact for the default 1 GHz of the vehicle's emulator)."""
        return t_ns * self.clock_frequency_hz // 1_000_000_000

    def send_frame(self, frame: FrameOfData) -> int:
        """Stream one frame (with the configured faults); returns the datagrams sent."""
        self.counters["frames"] += 1
        datagram = encode_frame(frame, self.version)
        if self.loss > 0 and self._rng.random() < self.loss:
            self.counters["lost"] += 1
            return 0
        out = [datagram]
        if self.reorder:
            if self._held is None:
                self._held = datagram
                return 0
            out = [datagram, self._held]
            self._held = None
        n = 0
        for d in out:
            n += self._send(d)
        return n

    def _send(self, datagram: bytes) -> int:
        targets = [(self.multicast_address, self.data_port)] if self.multicast else self.clients()
        n = 0
        for addr in targets:
            try:
                self._data.sendto(datagram, addr)
                n += 1
            except OSError as exc:  # a vanished client must not stop the stream
                log.debug("send to %s failed: %s", addr, exc)
        self.counters["sent"] += n
        return n

    def close(self) -> None:
        self._stop.set()
        self._cmd.close()
        self._thread.join(1.0)
        self._data.close()

    def __enter__(self) -> NatNetServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _free_udp_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def rigid_body_from_ned(body_id: int, frame: MocapFrame, position_ned: Vec3, q_frd_ned: Quat,
                        tracked: bool = True) -> RigidBodyData:
    """A NatNet rigid body of a NED/FRD pose in Motive's axes (untracked: zeros, identity, flag clear)."""
    if not tracked:
        return RigidBodyData(body_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, 0)
    p, q = frame.from_ned(position_ned, q_frd_ned)
    return RigidBodyData(body_id, p, (q[1], q[2], q[3], q[0]), 0.0, RB_TRACKING_VALID)


def stamped_frame(server: NatNetServer, frame_number: int, bodies: tuple[RigidBodyData, ...], t_capture_ns: int,
                  t_publish_ns: int) -> FrameOfData:
    """A frame captured (camera mid-exposure) at ``t_capture_ns`` and transmitted at ``t_publish_ns``, on the
    server's host clock (all of Motive's latency is counted as software latency: data received = mid-exposure)."""
    mid = server.ticks(t_capture_ns)
    return FrameOfData(frame_number, bodies, timestamp_s=t_capture_ns * 1e-9, mid_exposure_ticks=mid,
                       data_received_ticks=mid, transmit_ticks=server.ticks(t_publish_ns))


def frame_of_samples(server: NatNetServer, frame_number: int, bodies: Iterable[tuple[int, PoseSample]],
                     frame: MocapFrame) -> FrameOfData:
    """One frame holding each (streaming id, sample); stamps from the first sample (one capture per frame)."""
    pairs = list(bodies)
    rbs = tuple(rigid_body_from_ned(i, frame, s.position_ned, s.q_frd_ned, s.tracked) for i, s in pairs)
    first = pairs[0][1]
    return stamped_frame(server, frame_number, rbs, first.t_capture_ns, first.t_publish_ns)


class NatNetMocapEmulator:
    """The simulated vehicle's pose streamed as Motive streams it (module docstring); ``MocapEmulator``'s interface."""

    def __init__(self, body: str, sampler, *, frame: MocapFrame | None = None, body_id: int = 1, **server) -> None:
        self.body = body
        self.body_id = body_id
        self.key = f"natnet:{body}"
        self.sampler = sampler
        self.frame = frame or MocapFrame("yup")
        server.setdefault("clock_frequency_hz", 1_000_000_000)
        self.server = NatNetServer([RigidBodyDescription(body, body_id)], **server)

    @property
    def last_seq(self) -> int:
        return self.sampler.last_seq

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        return self.server.wait_for_client(timeout_s)

    def update(self, t_sim_ns: int, position_ned: Vec3, q_frd_ned: Quat, stamp_ns: int,
               publish_stamp_ns: int | None = None) -> list[PoseSample]:
        samples = self.sampler.step(t_sim_ns, position_ned, q_frd_ned, stamp_ns, publish_stamp_ns)
        for s in samples:
            # frame numbers are int32 on the wire
            self.server.send_frame(frame_of_samples(self.server, s.seq % (1 << 31), [(self.body_id, s)], self.frame))
        return samples

    def close(self) -> None:
        self.server.close()

    def __enter__(self) -> NatNetMocapEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_vehicle_natnet(cfg) -> NatNetMocapEmulator:
    """The vehicle's ``[mocap] transport = "natnet"`` stream (a ``VehicleConfig``): its sampler as the Zenoh
    emulator's, Motive's default Y-up axes, the host clock = the vehicle's stamps in nanoseconds."""
    from sim_bridge.mocap_emulator import MocapSampler

    mc = cfg.mocap
    sampler = MocapSampler(mc.rate_hz, mc.latency_s, mc.position_noise_m, mc.attitude_noise_rad, mc.dropouts,
                           mc.seed, occlusion_rate_hz=mc.occlusion_rate_hz, occlusion_mean_s=mc.occlusion_mean_s,
                           occlusion_max_s=mc.occlusion_max_s, occlusion_mode=mc.occlusion_mode,
                           jumps=mc.pose_jumps(), psi_line_rad=cfg.psi_line_rad)
    emulator = NatNetMocapEmulator(mc.body, sampler, host=mc.natnet_host, command_port=mc.natnet_port,
                                   multicast=mc.natnet_multicast, version=parse_version(mc.natnet_version))
    s = emulator.server
    log.info("mocap: NatNet %s %s on %s:%d (data port %d), body %r id %d at %.0f Hz", mc.natnet_version,
             "multicast" if s.multicast else "unicast", s.host, s.command_port, s.data_port, mc.body,
             emulator.body_id, mc.rate_hz)
    return emulator
