"""Live view: what a flight log gets, served to Foxglove over its WebSocket protocol (``foxglove-sdk``), plus a scene.

``LiveView(port)`` starts a ``foxglove.start_server`` on its own ``foxglove.Context`` (no global state) and
``tee(topic, schema_name, schema_data, payload, log_time_ns)`` mirrors one flight-log message: the same topic, the
same JSON payload, the same ``jsonschema`` schema as in the MCAP file (``offboard.flight_log.FlightLogWriter``
calls it on its writer thread, never on the control loop's). It also keeps a 3D scene on ``/pvtol/scene``
(``foxglove.SceneUpdate``): the vehicle as a box at its newest mocap pose and the set-point as a sphere at the
tick's reference (``x_d`` along the flight line, ``z_d`` up), both in frame ``ned``, which ``/tf``
(``foxglove.FrameTransform``) places under Foxglove's Z-up ``world`` (a half turn about North).

``pose(body, sample)`` mirrors one pose sample the way the mocap logs hold it (``/mocap/<body>/pose``,
``pvtol.MocapPose``) and shows it in the scene as a box named for the body: ``pvtol replay --foxglove`` calls it on
every publish (``tools.replay``'s ``on_publish``, not a Zenoh subscription, which would satisfy the replay's wait for
a subscriber). ``vehicle_tap(body)`` is the simulated vehicle's ``on_mocap`` callback (``pvtol vehicle
--foxglove``): the published samples on ``/mocap/<body>/pose`` (box ``mocap``) and the true pose at the same instants
on ``/sim/<body>/truth`` (same schema, ``t_capture_ns`` on the simulation's world clock; box ``vehicle``).

Nothing is encoded for a channel no client subscribed to (``Channel.has_sinks``), and the scene is rebuilt on a
thread of its own at most ``scene_rate_hz`` (30) times a second, so a replay at ``--speed max`` with nobody watching
pays one call per sample and the scene costs the publisher nothing.
Live log times are the wall clock (``time.time_ns``) except for ``tee``, which passes the flight log's.

Off by default: ``pvtol fly|vehicle|replay --foxglove [PORT]`` (8765). Connect Foxglove to ``ws://HOST:PORT``.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Sequence

import foxglove
from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Vector3,
)

from interfaces.frames import ned_from_planar
from interfaces.pose_json import POSE_SCHEMA, POSE_SCHEMA_NAME, pose_to_json
from interfaces.pose_wire import PoseSample, pose_key
from offboard.flight_log import encode_json
from tools.commands._foxglove import DEFAULT_PORT

SCENE_TOPIC = "/pvtol/scene"
TF_TOPIC = "/tf"
VEHICLE_ENTITY = "vehicle"
MOCAP_ENTITY = "mocap"
DEFAULT_SCENE_RATE_HZ = 30.0
_POSE_SCHEMA_DATA = encode_json(POSE_SCHEMA)
_BOX_COLORS = {MOCAP_ENTITY: (0.2, 0.9, 0.3, 0.5)}
_DEFAULT_BOX_COLOR = (0.1, 0.5, 1.0, 1.0)
log = logging.getLogger("tools.foxglove_live")


class LiveView:
    """A Foxglove WebSocket server fed by ``tee`` / ``pose`` / ``vehicle_tap`` (module docstring); ``close()``."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1", *, psi_line_rad: float = 0.0,
                 scene_rate_hz: float = DEFAULT_SCENE_RATE_HZ) -> None:
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name="pvtol", host=host, port=port, context=self.context)
        self.port = self.server.port
        self.psi_line_rad = psi_line_rad
        self._channels: dict[str, foxglove.Channel] = {}
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self.context)
        self._tf = FrameTransformChannel(TF_TOPIC, context=self.context)
        self._boxes: dict[str, tuple[Sequence[float], Sequence[float]]] = {}
        """Scene entity id -> (position NED, quaternion FRD->NED w, x, y, z) of its newest tracked pose."""
        self._setpoint: tuple[float, float, float] | None = None
        self._truth_seq = 0
        self.errors = 0
        self._dirty = False
        self._stop = threading.Event()
        self._scene_thread = threading.Thread(target=self._scene_loop, args=(1.0 / scene_rate_hz,), daemon=True,
                                              name="foxglove-scene")
        self._scene_thread.start()

    def _channel(self, topic: str, schema_name: str, schema_data: bytes) -> foxglove.Channel:
        ch = self._channels.get(topic)
        if ch is None:
            schema = foxglove.Schema(name=schema_name, encoding="jsonschema", data=schema_data)
            ch = self._channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="json",
                                                          context=self.context)
        return ch

    def _failed(self, topic: str) -> None:
        self.errors += 1
        if self.errors <= 3:
            log.exception("foxglove live view: %s not mirrored", topic)

    def tee(self, topic: str, schema_name: str, schema_data: bytes, payload: bytes, log_time_ns: int) -> None:
        """Mirror one flight-log message; errors are counted, never raised (the log must go on)."""
        try:
            self._channel(topic, schema_name, schema_data).log(payload, log_time=log_time_ns)
            if topic.startswith("/mocap/") or topic == "/pvtol/tick":
                self._update_scene(topic, json.loads(payload))
        except Exception:  # noqa: BLE001 - a live view must never stop the flight log
            self._failed(topic)

    def declare_bodies(self, bodies: Sequence[str]) -> None:
        """Advertise the bodies' pose channels now (a client can subscribe before the first sample)."""
        for body in bodies:
            self._channel("/" + pose_key(body), POSE_SCHEMA_NAME, _POSE_SCHEMA_DATA)

    def pose(self, body: str, sample: PoseSample, *, entity: str | None = None, topic: str | None = None) -> None:
        """Mirror one pose sample on ``topic`` (default ``/mocap/<body>/pose``) and move box ``entity`` (default
        the body's name) to it; errors are counted, never raised (the publisher must go on)."""
        topic = topic or "/" + pose_key(body)
        try:
            now = time.time_ns()
            ch = self._channel(topic, POSE_SCHEMA_NAME, _POSE_SCHEMA_DATA)
            if ch.has_sinks():
                ch.log(encode_json(pose_to_json(body, sample, now)), log_time=now)
            if sample.tracked:
                self._boxes[entity or body] = (sample.position_ned, sample.q_frd_ned)
                self._dirty = True
        except Exception:  # noqa: BLE001 - a live view must never stop the replay or the vehicle
            self._failed(topic)

    def vehicle_tap(self, body: str) -> Callable:
        """The simulated vehicle's ``on_mocap(samples, t_world_ns, true_position_ned, true_q_frd_ned)`` callback."""
        pose_key(body)  # validates the name
        truth_topic = f"/sim/{body}/truth"

        def on_mocap(samples: Sequence[PoseSample], t_world_ns: int, position_ned, q_frd_ned) -> None:
            for s in samples:
                self.pose(body, s, entity=MOCAP_ENTITY)
            truth = PoseSample(self._truth_seq, int(t_world_ns), time.time_ns(), True,
                               tuple(map(float, position_ned)), tuple(map(float, q_frd_ned)))
            self._truth_seq += 1
            self.pose(body, truth, entity=VEHICLE_ENTITY, topic=truth_topic)

        return on_mocap

    def _update_scene(self, topic: str, msg: dict) -> None:
        if topic == "/pvtol/tick":
            ref = msg.get("reference")
            if not ref:
                return
            self._setpoint = ned_from_planar(ref["x_d"], 0.0, ref["z_d"], self.psi_line_rad)
        else:
            if not msg.get("tracked") or msg.get("position_ned") is None:
                return
            self._boxes[VEHICLE_ENTITY] = (msg["position_ned"], msg["q_frd_ned"])
        self._dirty = True

    def _scene_loop(self, period_s: float) -> None:
        """Publish the scene when it changed (at most every ``period_s``), and once a second anyway (a client that
        subscribed after the last change sees it)."""
        last = 0.0
        while not self._stop.wait(period_s):
            now = time.monotonic()
            if (self._dirty or now - last >= 1.0) and (self._boxes or self._setpoint) and self._scene.has_sinks():
                self._dirty = False
                last = now
                try:
                    self._publish_scene(time.time_ns())
                except Exception:  # noqa: BLE001 - the scene must not end the live view
                    self._failed(SCENE_TOPIC)

    def _publish_scene(self, log_time_ns: int) -> None:
        entities = []
        for name, (p, q) in list(self._boxes.items()):
            pose = Pose(position=Vector3(x=p[0], y=p[1], z=p[2]),
                        orientation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]))
            r, g, b, a = _BOX_COLORS.get(name, _DEFAULT_BOX_COLOR)
            box = CubePrimitive(pose=pose, size=Vector3(x=0.4, y=0.4, z=0.08), color=Color(r=r, g=g, b=b, a=a))
            entities.append(SceneEntity(frame_id="ned", id=name, cubes=[box]))
        if self._setpoint is not None:
            n, e, d = self._setpoint
            sp = Pose(position=Vector3(x=n, y=e, z=d), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
            ball = SpherePrimitive(pose=sp, size=Vector3(x=0.15, y=0.15, z=0.15),
                                   color=Color(r=1.0, g=0.3, b=0.1, a=0.8))
            entities.append(SceneEntity(frame_id="ned", id="setpoint", spheres=[ball]))
        self._scene.log(SceneUpdate(entities=entities), log_time=log_time_ns)
        # NED under Z-up world: a half turn about North (x) maps (n, e, d) to (n, -e, -d)
        self._tf.log(FrameTransform(parent_frame_id="world", child_frame_id="ned",
                                    rotation=Quaternion(x=1.0, y=0.0, z=0.0, w=0.0)), log_time=log_time_ns)

    def close(self) -> None:
        self._stop.set()
        self._scene_thread.join(1.0)
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
