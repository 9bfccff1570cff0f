"""A Qualisys Track Manager real-time server (QTM RT protocol), over real TCP and UDP, for the mocap bridge's tests.

What real clients need of QTM, and no more: the official Python SDK (``qtm-rt`` 3.1, protocol 1.25 by default) and
the C++ SDK inside libmotioncapture's qualisys backend (``motioncapture``: protocol 1.19, 6D Euler, UDP streaming).
The reference is their source (qualisys_python_sdk ``qtm_rt/protocol.py`` / ``packet.py``; qualisys_cpp_sdk
``RTProtocol.cpp`` ``Connect``, ``SetVersion``, ``Read6DOFSettings``, ``StreamFrames``, ``Receive``;
``RTPacket.cpp`` ``SetData``, ``Get6DOFBody``, ``Get6DOFEulerBody``) and the QTM RT protocol documentation.

- Packets: 8-byte header (uint32 size including the header, uint32 type), little-endian: the server listens on
  the *base port + 1* only (22223 by default; the SDKs add 1 to the base port for little-endian protocol >= 1.1).
  Strings end with a NUL.
- Connecting: the welcome command string "QTM RT Interface connected"; ``Version X.Y`` -> "Version set to X.Y"
  (1.1 .. ``MAX_VERSION``; above, an error packet), ``Version`` -> "Version is X.Y"; ``QTMVersion``, ``ByteOrder``,
  ``GetState`` (an event packet: ``state``), ``TakeControl`` / ``ReleaseControl``.
- ``GetParameters ... 6D ...`` -> an XML packet with the bodies, in the layout of the client's version (before 1.21:
  ``<Bodies>`` count, ``RGBColor``, ``Point`` X/Y/Z elements and the ``Euler`` names; from 1.21: ``Color``
  attributes, residual and marker settings, ``Points``, ``Data_origin`` / ``Data_orientation``; the Euler names in
  ``General/EulerAngles``). ``General`` gives the frequency.
- ``StreamFrames AllFrames|Frequency:N|FrequencyDivisor:N [UDP[:ADDR]:PORT] COMPONENTS`` (no answer, as QTM: the
  first frame is the answer) streams every frame over TCP, or over UDP to ADDR (default: the client's address) and
  PORT; ``StreamFrames Stop``. ``GetCurrentFrame COMPONENTS`` -> the newest frame, or a "no more data" packet.
- Data packet: int64 timestamp [µs], uint32 frame number, uint32 component count, then each component (uint32 size
  including its 8-byte header, uint32 type). Components: ``6D`` (position [mm] float32 x3, rotation matrix float32 x9
  column by column: the body's axes in the global frame), ``6DRes`` (+ residual [mm]), ``6DEuler`` (position, three
  angles [deg]: QTM's default "Qualisys standard" rotation R = Rx(a1) Ry(a2) Rz(a3), which libmotioncapture composes
  back), ``6DEulerRes``, and the 3D components with no markers (libmotioncapture asks for ``3DNoLabels`` too). Each
  6D component starts with the body count and the two 2D drop-rate fields (0). An untracked body is NaN in every
  float, as QTM sends it.

``QtmServer(bodies)`` serves on a thread of its own (one per client). ``send_frame(number, timestamp_us, poses)``
streams one frame to every streaming client: ``poses`` is one ``(position_m, R)`` in QTM's axes, or ``None``
(untracked), per body. ``qtm_pose_from_ned(frame, position_ned, q_frd_ned)`` maps a NED/FRD pose into them.

Not emulated: big-endian and protocol 1.0 ports, OSC, discovery, images, analog, force, skeletons, commands that
control a measurement (``New``, ``Start``, ``Load``, ...; they get an error packet, as QTM answers a client that is
not in control).
"""

from __future__ import annotations

import contextlib
import logging
import math
import socket
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from xml.sax.saxutils import escape

import numpy as np
from scipy.spatial.transform import Rotation

from interfaces.frames import MocapFrame, Quat, Vec3

log = logging.getLogger("sim_bridge.qtm")

DEFAULT_BASE_PORT = 22222
"""QTM's base port; the little-endian RT port is base + 1."""
PACKET_ERROR, PACKET_COMMAND, PACKET_XML, PACKET_DATA, PACKET_NO_MORE_DATA, PACKET_EVENT = 0, 1, 2, 3, 4, 6
EVENT_CONNECTED = 1
EVENT_RT_FROM_FILE_STARTED = 8
WELCOME = "QTM RT Interface connected"
MAX_VERSION = (1, 25)
"""Newest protocol version served (qtm-rt 3.1's default); QTM itself serves newer ones."""
DEFAULT_VERSION = (1, 1)
"""What QTM uses for a client that sends no ``Version`` command."""
QTM_VERSION = "QTM Version is 2024.2 (build 12345)"
COMPONENTS = {"3d": 1, "3dnolabels": 2, "6d": 5, "6deuler": 6, "3dres": 9, "3dnolabelsres": 10, "6dres": 11,
              "6deulerres": 12}
"""The components served, by their ``StreamFrames`` names (case-insensitive), with their type numbers."""
_HEADER = struct.Struct("<II")
_DATA_HEADER = struct.Struct("<qII")
_6D_HEADER = struct.Struct("<IHH")
_NAN = float("nan")

Pose = tuple[Vec3, np.ndarray]
"""Position [m] and rotation matrix (body axes in the global frame), in QTM's axes."""


def qtm_pose_from_ned(frame: MocapFrame, position_ned: Vec3, q_frd_ned: Quat) -> Pose:
    """A NED/FRD pose in QTM's axes (``frame``, Z-up by default for ``--system qualisys``)."""
    p, q = frame.from_ned(position_ned, q_frd_ned)
    w, x, y, z = q
    return p, Rotation.from_quat([x, y, z, w]).as_matrix()


def _packet(kind: int, body: bytes) -> bytes:
    return _HEADER.pack(_HEADER.size + len(body), kind) + body


def _string(kind: int, text: str) -> bytes:
    return _packet(kind, text.encode() + b"\0")


def _body_floats(pose: Pose | None, kind: str) -> tuple[float, ...]:
    """One body of a 6D component: position [mm] then the rotation (matrix by columns, or Euler [deg])."""
    euler = kind.startswith("6deuler")
    n_rot = 3 if euler else 9
    res = kind.endswith("res")
    if pose is None:
        return (_NAN,) * (3 + n_rot + res)
    p, r = pose
    pos = tuple(1000.0 * v for v in p)
    if euler:
        rot = tuple(math.degrees(a) for a in Rotation.from_matrix(r).as_euler("XYZ"))
    else:
        rot = tuple(float(v) for v in np.asarray(r).T.reshape(9))
    return pos + rot + ((0.0,) if res else ())


def encode_component(kind: str, poses: Sequence[Pose | None]) -> bytes:
    """One data component (``COMPONENTS``) of a frame; the 3D ones carry no marker."""
    if kind.startswith("6d"):
        floats = [v for pose in poses for v in _body_floats(pose, kind)]
        body = _6D_HEADER.pack(len(poses), 0, 0) + struct.pack(f"<{len(floats)}f", *floats)
    else:
        body = _6D_HEADER.pack(0, 0, 0)
    return _HEADER.pack(_HEADER.size + len(body), COMPONENTS[kind]) + body


def encode_frame(frame_number: int, timestamp_us: int, poses: Sequence[Pose | None],
                 components: Sequence[str]) -> bytes:
    comps = b"".join(encode_component(c, poses) for c in components)
    return _packet(PACKET_DATA, _DATA_HEADER.pack(timestamp_us, frame_number, len(components)) + comps)


def parameters_xml(bodies: Sequence[str], version: tuple[int, int], frequency_hz: float) -> str:
    """The ``GetParameters General 6D`` answer in the layout of protocol ``version`` (module docstring)."""
    points = ((0.0, 0.0, 0.0), (100.0, 0.0, 0.0), (0.0, 80.0, 0.0))
    general = (f"<General><Frequency>{frequency_hz:g}</Frequency><Capture_Time>0</Capture_Time>"
               + ('<EulerAngles First="Roll" Second="Pitch" Third="Yaw" />' if version >= (1, 21) else "")
               + "</General>")
    parts = []
    if version >= (1, 21):
        orient = " ".join(f'R{i}{j}="{float(i == j):g}"' for i in (1, 2, 3) for j in (1, 2, 3))
        for name in bodies:
            pts = "".join(f'<Point X="{x:g}" Y="{y:g}" Z="{z:g}" Virtual="0" PhysicalId="0" Name="{k + 1}"/>'
                          for k, (x, y, z) in enumerate(points))
            parts.append(f"<Body><Name>{escape(name)}</Name><Enabled>true</Enabled><Color R=\"0\" G=\"128\" "
                         f"B=\"255\"/><MaximumResidual>10</MaximumResidual><MinimumMarkersInBody>3"
                         f"</MinimumMarkersInBody><BoneLengthTolerance>5</BoneLengthTolerance><Filter "
                         f"Preset=\"No filter\"/><Points>{pts}</Points><Data_origin X=\"0\" Y=\"0\" Z=\"0\" "
                         f"Relative_body=\"0\">0</Data_origin><Data_orientation {orient} Relative_body=\"0\">0"
                         f"</Data_orientation></Body>")
        six = "<The_6D>" + "".join(parts) + "</The_6D>"
    else:
        for name in bodies:
            pts = "".join(f"<Point><X>{x:g}</X><Y>{y:g}</Y><Z>{z:g}</Z></Point>" for x, y, z in points)
            parts.append(f"<Body><Name>{escape(name)}</Name><RGBColor>16744448</RGBColor>{pts}</Body>")
        euler = ("<Euler><First>Roll</First><Second>Pitch</Second><Third>Yaw</Third></Euler>"
                 if version >= (1, 16) else "")
        six = f"<The_6D><Bodies>{len(bodies)}</Bodies>" + "".join(parts) + euler + "</The_6D>"
    tag = f"QTM_Parameters_Ver_{version[0]}.{version[1]}"
    return f"<{tag}>{general}{six}</{tag}>"


@dataclass
class _Client:
    sock: socket.socket
    addr: tuple[str, int]
    version: tuple[int, int] = DEFAULT_VERSION
    components: tuple[str, ...] = ()
    udp: tuple[str, int] | None = None
    divisor: int = 1
    lock: threading.Lock = field(default_factory=threading.Lock)


class QtmServer:
    """The RT server (module docstring); ``close()`` stops it. ``port`` is the little-endian RT port."""

    def __init__(self, bodies: Sequence[str], *, host: str = "127.0.0.1", port: int = DEFAULT_BASE_PORT + 1,
                 frequency_hz: float = 120.0, state: int = EVENT_CONNECTED) -> None:
        self.bodies = list(bodies)
        self.frequency_hz = frequency_hz
        self.state = state
        self._listen = socket.create_server((host, port))
        self.host, self.port = self._listen.getsockname()[:2]
        self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._latest: tuple[int, int, list[Pose | None]] | None = None
        self._stop = threading.Event()
        self.counters = {"clients": 0, "frames": 0, "sent": 0, "errors": 0}
        self._thread = threading.Thread(target=self._accept, name="qtm-accept", daemon=True)
        self._thread.start()

    @property
    def base_port(self) -> int:
        """What a client is told as the port (``motioncapture``'s ``port``, QTM's "base port")."""
        return self.port - 1

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                sock, addr = self._listen.accept()
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client = _Client(sock, addr)
            with self._lock:
                self._clients.append(client)
            self.counters["clients"] += 1
            self._send(client, _string(PACKET_COMMAND, WELCOME))
            threading.Thread(target=self._serve, args=(client,), name="qtm-client", daemon=True).start()

    def _serve(self, client: _Client) -> None:
        buf = b""
        try:
            while not self._stop.is_set():
                data = client.sock.recv(65536)
                if not data:
                    break
                buf += data
                while len(buf) >= _HEADER.size:
                    size, kind = _HEADER.unpack_from(buf)
                    if size < _HEADER.size or size > 1 << 20:
                        raise ValueError(f"bad packet size {size}")
                    if len(buf) < size:
                        break
                    body, buf = buf[_HEADER.size:size], buf[size:]
                    if kind == PACKET_COMMAND:
                        self._command(client, body.rstrip(b"\0").decode(errors="replace").strip())
                    else:
                        self._send(client, _string(PACKET_ERROR, "Setting parameters failed"))
        except (OSError, ValueError) as exc:
            log.debug("qtm client %s: %s", client.addr, exc)
        finally:
            with self._lock:
                if client in self._clients:
                    self._clients.remove(client)
            client.sock.close()

    def _command(self, client: _Client, text: str) -> None:
        words = text.split()
        cmd = words[0].lower() if words else ""
        args = words[1:]
        reply = None
        if cmd == "version":
            reply = self._version(client, args)
        elif cmd == "qtmversion":
            reply = _string(PACKET_COMMAND, QTM_VERSION)
        elif cmd == "byteorder":
            reply = _string(PACKET_COMMAND, "Byte order is little endian")
        elif cmd in ("getstate", "getlastevent"):
            reply = _packet(PACKET_EVENT, bytes([self.state]))
        elif cmd == "takecontrol":
            reply = _string(PACKET_COMMAND, "You are now master")
        elif cmd == "releasecontrol":
            reply = _string(PACKET_COMMAND, "You are now a regular client")
        elif cmd == "getparameters":
            reply = _string(PACKET_XML, parameters_xml(self.bodies, client.version, self.frequency_hz))
        elif cmd == "streamframes":
            reply = self._stream(client, args)
        elif cmd == "getcurrentframe":
            reply = self._current(args)
        else:
            reply = _string(PACKET_ERROR, f"Command not supported by the pvtol QTM emulator: {text}")
        if reply is not None:
            self._send(client, reply)

    def _version(self, client: _Client, args: list[str]) -> bytes:
        if not args:
            return _string(PACKET_COMMAND, f"Version is {client.version[0]}.{client.version[1]}")
        try:
            major, minor = (int(v) for v in args[0].split("."))
        except ValueError:
            return _string(PACKET_ERROR, "Version NOT supported")
        if not (1, 1) <= (major, minor) <= MAX_VERSION:
            return _string(PACKET_ERROR, "Version NOT supported")
        client.version = (major, minor)
        return _string(PACKET_COMMAND, f"Version set to {major}.{minor}")

    def _components(self, names: list[str]) -> tuple[str, ...] | str:
        comps = tuple(n.lower() for n in names)
        bad = [n for n, c in zip(names, comps, strict=True) if c not in COMPONENTS]
        if bad or not comps:
            return f"Data component not supported by the pvtol QTM emulator: {' '.join(bad) or '(none)'}"
        return comps

    def _stream(self, client: _Client, args: list[str]) -> bytes | None:
        if not args:
            return _string(PACKET_ERROR, "Parse error")
        rate = args[0].lower()
        if rate == "stop":
            client.components = ()
            return None
        if rate == "allframes":
            divisor = 1
        elif rate.startswith(("frequency:", "frequencydivisor:")):
            try:
                n = float(rate.split(":", 1)[1])
            except ValueError:
                return _string(PACKET_ERROR, "Parse error")
            if n <= 0:
                return _string(PACKET_ERROR, "Parse error")
            divisor = int(n) if rate.startswith("frequencydivisor") else max(1, round(self.frequency_hz / n))
        else:
            return _string(PACKET_ERROR, "Parse error")
        rest = args[1:]
        udp = None
        if rest and rest[0].lower().startswith("udp:"):
            parts = rest.pop(0).split(":")
            try:
                udp = (parts[1] if len(parts) == 3 else client.addr[0], int(parts[-1]))
            except ValueError:
                return _string(PACKET_ERROR, "Parse error")
        comps = self._components(rest)
        if isinstance(comps, str):
            return _string(PACKET_ERROR, comps)
        client.udp, client.divisor, client.components = udp, divisor, comps
        return None

    def _current(self, args: list[str]) -> bytes:
        comps = self._components(args)
        if isinstance(comps, str):
            return _string(PACKET_ERROR, comps)
        if self._latest is None:
            return _packet(PACKET_NO_MORE_DATA, b"")
        number, stamp, poses = self._latest
        return encode_frame(number, stamp, poses, comps)

    def _send(self, client: _Client, data: bytes) -> None:
        try:
            with client.lock:
                client.sock.sendall(data)
        except OSError as exc:
            self.counters["errors"] += 1
            log.debug("qtm client %s: %s", client.addr, exc)

    def send_frame(self, frame_number: int, timestamp_us: int, poses: Sequence[Pose | None]) -> int:
        """Stream one frame (``poses``: one per body, in ``bodies`` order) to every streaming client."""
        if len(poses) != len(self.bodies):
            raise ValueError(f"{len(poses)} poses for {len(self.bodies)} bodies")
        poses = list(poses)
        self._latest = (frame_number, timestamp_us, poses)
        self.counters["frames"] += 1
        with self._lock:
            clients = [c for c in self._clients if c.components and frame_number % c.divisor == 0]
        for c in clients:
            data = encode_frame(frame_number, timestamp_us, poses, c.components)
            if c.udp is None:
                self._send(c, data)
            else:
                try:
                    self._udp.sendto(data, c.udp)
                except OSError as exc:
                    self.counters["errors"] += 1
                    log.debug("qtm UDP to %s: %s", c.udp, exc)
                    continue
            self.counters["sent"] += 1
        return len(clients)

    def streaming_clients(self) -> int:
        with self._lock:
            return sum(1 for c in self._clients if c.components)

    def wait_for_client(self, timeout_s: float) -> bool:
        """Wait until a client streams (or time-out)."""
        end = time.monotonic() + timeout_s
        while not self.streaming_clients():
            if time.monotonic() >= end:
                return False
            time.sleep(0.01)
        return True

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._listen.shutdown(socket.SHUT_RDWR)
        self._listen.close()
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            with contextlib.suppress(OSError):
                c.sock.shutdown(socket.SHUT_RDWR)
            c.sock.close()
        self._udp.close()
        self._thread.join(2.0)

    def __enter__(self) -> QtmServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class QtmMocapEmulator:
    """The simulated vehicle's pose served as QTM serves it (``[mocap] transport = "qtm"``); ``MocapEmulator``'s
    interface. ``MocapSampler`` (rate, latency, noise, dropouts, occlusions, jumps) then one frame per published
    sample: frame number = the sample's seq, timestamp = its capture stamp [µs], the pose in QTM's Z-up axes (NaN when
    untracked)."""

    def __init__(self, body: str, sampler, *, frame: MocapFrame | None = None, **server) -> None:
        self.body = body
        self.key = f"qtm:{body}"
        self.sampler = sampler
        self.frame = frame or MocapFrame("zup")
        self.server = QtmServer([body], frequency_hz=sampler.rate_hz, **server)

    @property
    def last_seq(self) -> int:
        return self.sampler.last_seq

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        return self.server.wait_for_client(timeout_s)

    def update(self, t_sim_ns: int, position_ned: Vec3, q_frd_ned: Quat, stamp_ns: int,
               publish_stamp_ns: int | None = None) -> list:
        samples = self.sampler.step(t_sim_ns, position_ned, q_frd_ned, stamp_ns, publish_stamp_ns)
        for s in samples:
            pose = qtm_pose_from_ned(self.frame, s.position_ned, s.q_frd_ned) if s.tracked else None
            self.server.send_frame(s.seq % (1 << 32), s.t_capture_ns // 1000, [pose])
        return samples

    def close(self) -> None:
        self.server.close()

    def __enter__(self) -> QtmMocapEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_vehicle_qtm(cfg) -> QtmMocapEmulator:
    """The vehicle's ``[mocap] transport = "qtm"`` stream (a ``VehicleConfig``): its sampler as the Zenoh emulator's,
    on ``[mocap] natnet_host`` and the RT port ``qtm_port + 1``."""
    from sim_bridge.mocap_emulator import MocapSampler

    mc = cfg.mocap
    sampler = MocapSampler(mc.rate_hz, mc.latency_s, mc.position_noise_m, mc.attitude_noise_rad, mc.dropouts,
                           mc.seed, occlusion_rate_hz=mc.occlusion_rate_hz, occlusion_mean_s=mc.occlusion_mean_s,
                           occlusion_max_s=mc.occlusion_max_s, occlusion_mode=mc.occlusion_mode,
                           jumps=mc.pose_jumps(), psi_line_rad=cfg.psi_line_rad)
    emulator = QtmMocapEmulator(mc.body, sampler, host=mc.natnet_host, port=mc.qtm_port + 1 if mc.qtm_port else 0)
    s = emulator.server
    log.info("mocap: QTM RT on %s:%d (base port %d), body %r at %.0f Hz", s.host, s.port, s.base_port, mc.body,
             mc.rate_hz)
    return emulator
