"""Live view: what a flight log gets, served to Foxglove over its WebSocket protocol (``foxglove-sdk``), plus a scene.

``LiveView(port)`` starts a ``foxglove.start_server`` on its own ``foxglove.Context`` (no global state) and
``tee(topic, schema_name, schema_data, payload, log_time_ns)`` mirrors one flight-log message: the same topic, the
same JSON payload, the same ``jsonschema`` schema as in the MCAP file (``offboard.flight_log.FlightLogWriter``
calls it on its writer thread, never on the control loop's). It also keeps a 3D scene on ``/pvtol/scene``
(``foxglove.SceneUpdate``): the vehicle as a box at its newest mocap pose and the set-point as a sphere at the
tick's reference (``x_d`` along the flight line, ``z_d`` up), both in frame ``ned``, which ``/tf``
(``foxglove.FrameTransform``) places under Foxglove's Z-up ``world`` (a half turn about North).

Off by default: ``pvtol fly --foxglove [PORT]`` (8765). Connect Foxglove to ``ws://HOST:PORT``.
"""

from __future__ import annotations

import json
import logging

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

DEFAULT_PORT = 8765
SCENE_TOPIC = "/pvtol/scene"
TF_TOPIC = "/tf"
log = logging.getLogger("tools.foxglove_live")


class LiveView:
    """A Foxglove WebSocket server fed by ``tee`` (module docstring). ``close()`` stops it."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1", *, psi_line_rad: float = 0.0) -> None:
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name="pvtol", host=host, port=port, context=self.context)
        self.port = self.server.port
        self.psi_line_rad = psi_line_rad
        self._channels: dict[str, foxglove.Channel] = {}
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self.context)
        self._tf = FrameTransformChannel(TF_TOPIC, context=self.context)
        self._vehicle: tuple[list[float], list[float]] | None = None
        self._setpoint: tuple[float, float, float] | None = None
        self.errors = 0

    def tee(self, topic: str, schema_name: str, schema_data: bytes, payload: bytes, log_time_ns: int) -> None:
        """Mirror one flight-log message; errors are counted, never raised (the log must go on)."""
        try:
            ch = self._channels.get(topic)
            if ch is None:
                schema = foxglove.Schema(name=schema_name, encoding="jsonschema", data=schema_data)
                ch = self._channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="json",
                                                              context=self.context)
            ch.log(payload, log_time=log_time_ns)
            if topic.startswith("/mocap/") or topic == "/pvtol/tick":
                self._update_scene(topic, json.loads(payload), log_time_ns)
        except Exception:  # noqa: BLE001 - a live view must never stop the flight log
            self.errors += 1
            if self.errors <= 3:
                log.exception("foxglove live view: %s not mirrored", topic)

    def _update_scene(self, topic: str, msg: dict, log_time_ns: int) -> None:
        if topic == "/pvtol/tick":
            ref = msg.get("reference")
            if not ref:
                return
            self._setpoint = ned_from_planar(ref["x_d"], 0.0, ref["z_d"], self.psi_line_rad)
        else:
            if not msg.get("tracked") or msg.get("position_ned") is None:
                return
            self._vehicle = (msg["position_ned"], msg["q_frd_ned"])
        self._publish_scene(log_time_ns)

    def _publish_scene(self, log_time_ns: int) -> None:
        entities = []
        if self._vehicle is not None:
            p, q = self._vehicle
            pose = Pose(position=Vector3(x=p[0], y=p[1], z=p[2]),
                        orientation=Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]))
            box = CubePrimitive(pose=pose, size=Vector3(x=0.4, y=0.4, z=0.08), color=Color(r=0.1, g=0.5, b=1.0, a=1.0))
            entities.append(SceneEntity(frame_id="ned", id="vehicle", cubes=[box]))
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
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
