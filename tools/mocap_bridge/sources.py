"""What a mocap system gives per frame: ``Observation``s in the system's own axes, stamped.

``NatNetSource`` (``--system natnet``) reads ``natnet_client.NatNetClient``. Capture time (``stamp``):

- ``latency`` (default): receive time (CLOCK_REALTIME) minus Motive's own latency figure, transmit minus camera
  mid-exposure (``TransmitTimestamp - CameraMidExposureTimestamp`` over the host clock frequency, as the SDK's
  SampleClient computes "software latency" plus the camera part); the network hop is not counted (loopback or a
  switch: tens of microseconds).
- ``server``: Motive's clock as is (mid-exposure and transmit ticks in nanoseconds): for a server whose clock is the
  consumer's (the simulated vehicle's emulator, lockstep).
- ``receive``: receive time.

``MotionCaptureSource`` (Vicon, Qualisys, VRPN, OptiTrack through the ``motioncapture`` package, libmotioncapture):
its Python binding gives ``waitForNextFrame()`` and ``rigidBodies`` (name -> position, rotation w/x/y/z) and no
latency or timestamp, so the capture time is the receive time; a selected body missing from a frame (the library
leaves occluded bodies out) or with a non-finite pose is untracked. ``waitForNextFrame`` blocks without a timeout,
so it runs on a worker thread that keeps only the newest frame; the bridge's loop stays interruptible.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from interfaces.frames import Quat, Vec3
from interfaces.natnet import NatNetError
from tools.mocap_bridge.config import NATNET, MocapBridgeConfig, MocapBridgeError
from tools.mocap_bridge.natnet_client import NatNetClient


@dataclass(frozen=True, slots=True)
class Observation:
    """One body in one frame, in the mocap's axes."""

    name: str
    source_id: int | None
    tracked: bool
    position: Vec3
    q_wxyz: Quat
    frame_number: int | None
    t_capture_ns: int
    t_publish_ns: int | None = None
    """The stamp to publish with (``server`` stamps); None: the bridge's clock when it publishes."""
    latency_s: float | None = None
    """The mocap system's own latency figure for this frame (Motive: transmit - mid-exposure)."""


class NatNetSource:
    reconnects = True
    """Frames that stop are asked for again (NAT_CONNECT every second): a restarted Motive is followed."""

    def __init__(self, cfg: MocapBridgeConfig) -> None:
        self.stamp = cfg.stamp
        try:
            self.client = NatNetClient(cfg.server, cfg.command_port, interface=cfg.interface,
                                       multicast=cfg.multicast, multicast_address=cfg.multicast_address,
                                       data_port=cfg.data_port, version=cfg.natnet_version)
        except OSError as exc:
            raise MocapBridgeError(f"cannot open the NatNet sockets for {cfg.server}:{cfg.command_port} "
                                   f"(interface {cfg.interface}): {exc}") from None
        self.where = f"NatNet server {cfg.server}:{cfg.command_port}"

    def describe(self) -> str:
        return self.client.describe()

    def diagnose(self) -> str:
        """Why nothing arrived, from what was heard."""
        c = self.client
        if c.info is None:
            return (f"no answer from the {self.where} ({c.counters.connects_sent} NAT_CONNECT sent): is Motive "
                    "running with streaming on, and the address and command port right?")
        if c.counters.decode_errors:
            return (f"{c.describe()}: frames arrive but do not decode ({c.counters.last_error}); "
                    "try --natnet-version")
        return (f"{c.describe()} answered but no frame arrived: check the transmission type "
                "(--multicast/--unicast), the interface (--interface) and a firewall on the data port")

    def counters(self) -> dict:
        return self.client.counters.as_dict()

    def _stamps(self, frame, t_receive_ns: int) -> tuple[int, int | None, float | None]:
        info = self.client.info
        freq = info.clock_frequency_hz if info is not None else None
        latency = None
        if freq and frame.transmit_ticks >= frame.mid_exposure_ticks > 0:
            latency = (frame.transmit_ticks - frame.mid_exposure_ticks) / freq
        if self.stamp == "server" and freq:
            return (frame.mid_exposure_ticks * 1_000_000_000 // freq,
                    frame.transmit_ticks * 1_000_000_000 // freq, latency)
        if self.stamp == "latency" and latency is not None:
            return t_receive_ns - round(latency * 1e9), None, latency
        return t_receive_ns, None, latency

    def poll(self, timeout_s: float) -> list[list[Observation]]:
        try:
            frames = self.client.poll(timeout_s)
        except NatNetError as exc:
            raise MocapBridgeError(f"{self.where}: {exc.detail}") from None
        out = []
        for frame, t_receive in frames:
            t_cap, t_pub, latency = self._stamps(frame, t_receive)
            names = self.client.names
            out.append([
                Observation(names.get(rb.id, ""), rb.id, rb.tracking_valid, rb.position, rb.q_wxyz,
                            frame.frame_number, t_cap, t_pub, latency)
                for rb in frame.rigid_bodies
            ])
        return out

    def close(self) -> None:
        self.client.close()


def connect_motioncapture(cfg: MocapBridgeConfig, library=None):
    """``motioncapture.connect(system, {"hostname": ..., "port": ...})``; one-line errors when it cannot."""
    if library is None:
        try:
            import motioncapture as library  # noqa: PLC0415 - optional dependency, only for these systems
        except ImportError:
            raise MocapBridgeError(f"--system {cfg.system} needs the motioncapture package "
                                   "(pip install 'pvtol-offboard[mocap]')") from None
    # libmotioncapture's connect options (src/motioncapture.cpp): hostname for all; port (Qualisys RT);
    # port_command and interface_ip (its multicast-only NatNet client); unknown keys are ignored
    options = {"hostname": cfg.server, "interface_ip": cfg.interface}
    if cfg.port is not None:
        options["port"] = options["port_command"] = str(cfg.port)
    try:
        return library.connect(cfg.system, options)
    except RuntimeError as exc:
        raise MocapBridgeError(f"motioncapture {cfg.system} at {cfg.server}: {exc}") from None


class MotionCaptureSource:
    """``connect()`` gives a ``motioncapture.MotionCapture`` (or anything with ``waitForNextFrame`` and
    ``rigidBodies``); it is called on the worker thread too (libmotioncapture's Vicon and OptiTrack connects block
    until the server answers)."""

    reconnects = False
    """libmotioncapture cannot follow a server that went away: its qualisys ``waitForNextFrame`` loops on the dead
    connection for ever (src/qualisys.cpp), seen with the QTM emulator; the bridge ends with an error instead
    (``run``), for a supervisor to start it again."""

    def __init__(self, connect, cfg: MocapBridgeConfig, *, clock_ns=time.time_ns) -> None:
        self._connect = connect
        self.mocap = None
        self.system = cfg.system
        self.where = f"{cfg.system} server {cfg.server}"
        self.selected = [b.source_name for b in cfg.bodies if b.source_name is not None]
        self._clock_ns = clock_ns
        self._cond = threading.Condition()
        self._latest: tuple[dict, int] | None = None
        self._frames = 0
        self.error: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._worker, name="motioncapture", daemon=True)
        self._thread.start()

    def describe(self) -> str:
        return f"motioncapture {self.system}"

    def diagnose(self) -> str:
        if self.error:
            return self.error if self.error.startswith(("motioncapture", "--system")) else f"{self.where}: {self.error}"
        if self.mocap is None:
            return f"the {self.where} did not answer the connection: is it running, and are the host and port right?"
        return f"no frame from the {self.where}: is it streaming, and are the host and port right?"

    def diagnose_lost(self, silent_s: float) -> str:
        """Why the bridge gives up after frames had come (``reconnects`` is False)."""
        return (f"no frame from the {self.where} for {silent_s:.1f} s after {self._frames} frames, and "
                f"{self.describe()} cannot reconnect: start the bridge again once the server streams (a supervisor "
                "that restarts it on exit code 1 does it)")

    def counters(self) -> dict:
        return {"frames": self._frames}

    def _worker(self) -> None:
        try:
            self.mocap = self._connect()
        except Exception as exc:  # noqa: BLE001 - MocapBridgeError or the library's own
            self.error = str(exc) or type(exc).__name__
            return
        while not self._stop.is_set():
            try:
                self.mocap.waitForNextFrame()
                bodies = {name: (tuple(float(c) for c in rb.position),
                                 (float(rb.rotation.w), float(rb.rotation.x), float(rb.rotation.y),
                                  float(rb.rotation.z)))
                          for name, rb in self.mocap.rigidBodies.items()}
            except Exception as exc:  # noqa: BLE001 - the library's errors end the stream with their text
                self.error = str(exc) or type(exc).__name__
                return
            t = self._clock_ns()
            with self._cond:
                self._latest = (bodies, t)
                self._frames += 1
                self._cond.notify_all()

    def poll(self, timeout_s: float) -> list[list[Observation]]:
        with self._cond:
            if self._latest is None:
                self._cond.wait(timeout_s)
            latest, self._latest = self._latest, None
        if latest is None:
            if self.error and not self._thread.is_alive():
                raise MocapBridgeError(self.diagnose())
            return []
        bodies, t = latest
        obs = []
        for name in self.selected or list(bodies):
            pose = bodies.get(name)
            ok = pose is not None and all(math.isfinite(v) for v in (*pose[0], *pose[1]))
            if ok:
                obs.append(Observation(name, None, True, pose[0], pose[1], None, t))
            else:
                obs.append(Observation(name, None, False, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), None, t))
        return [obs]

    def close(self, timeout_s: float = 2.0) -> None:
        # Join the worker: a thread still inside the library at interpreter exit aborts the process (pybind11
        # re-acquiring the GIL during finalisation). A live system returns from waitForNextFrame within a frame.
        self._stop.set()
        self._thread.join(timeout_s)


def open_source(cfg: MocapBridgeConfig, library=None):
    if cfg.system == NATNET:
        return NatNetSource(cfg)
    return MotionCaptureSource(lambda: connect_motioncapture(cfg, library), cfg)
