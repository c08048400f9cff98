"""The terramech node: wheel slip, wheel-soil forces, sinkage and the online soil estimate, live.

Subscribes (topic names and QoS are parameters):
    /joint_states  sensor_msgs/JointState  wheel spin (velocity) and torque (effort) per wheel joint
    /odom          nav_msgs/Odometry       body twist (in the child frame, REP-103)
    /imu           sensor_msgs/Imu         attitude for the wheel loads (orientation, else accelerometer)
    (optional, parameter topics.wheel_measurements, default "": off; e.g. /wheel_measurements)
                   terramech_msgs/WheelMeasurement  measured per-wheel sinkage and/or normal load where a
                   testbed or rover has sensors (NaN field: not measured). A measurement fresh within
                   alignment.max_measurement_age_s of a joint state replaces, for that wheel, the sinkage
                   equilibrium (sinkage_measured true, flag SINKAGE_MEASURED) and/or the static load
                   distribution (load_n = the measured load, flag LOAD_MEASURED in the diagnostics' per-wheel
                   "flags"; WheelTerrainState has no load_measured field). Unknown wheel, non-finite,
                   negative or absurd values (sinkage above the wheel radius, load above
                   limits.max_wheel_load_n): rate-limited warning and diagnostics, the value is ignored.
Publishes, per joint-state message and per wheel <w>:
    terramech/<w>/wrench   geometry_msgs/WrenchStamped   in the wheel's contact frame (DESIGN.md:
                           force.x = drawbar pull, force.z = normal load, torque.y = resistance torque)
    terramech/<w>/state    terramech_msgs/WheelTerrainState
and terramech/soil_estimate (terramech_msgs/SoilEstimate) once per estimator update, /diagnostics
(diagnostic_msgs/DiagnosticArray: input rates, staleness, per-wheel and estimator health) every
diagnostics.period_s.

All processing is :class:`terramech_core.pipeline.Pipeline` (the same object ``terramech replay``
runs); this module only converts messages and publishes. Parameters are declared with descriptors
(terramech_core.pipeline.PARAMETERS) and validated: a bad value is refused naming it (at start-up the
node logs the error and exits with status 2). ``use_sim_time`` is honoured (all times come from the
node clock). Start without launch:

    terramech_node --ros-args --params-file config/granite.yaml
"""

from __future__ import annotations

import os
import sys
from typing import Any

import rclpy
import rclpy.exceptions
import rclpy.executors
import rclpy.logging
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header

from terramech_core.pipeline import (
    PARAMETER_INDEX,
    PARAMETERS,
    Pipeline,
    PipelineConfig,
    PipelineConfigError,
    StepResult,
    WarningRecord,
    check_parameters,
)
from terramech_msgs.msg import SoilEstimate, WheelMeasurement, WheelTerrainState

from .conversions import (
    RclpyTypes,
    RosbagsTypes,
    SoilEstimateEncoder,
    WheelCdrPacker,
    check_packed,
    check_packed_soil,
    diagnostics_msg,
    fill_wheel_msgs,
    imu_args,
    joint_state_args,
    odometry_args,
    soil_msg,
    wheel_measurement_args,
    wrench_msg,
)

_TYPES = {
    "string": Parameter.Type.STRING, "bool": Parameter.Type.BOOL, "integer": Parameter.Type.INTEGER,
    "double": Parameter.Type.DOUBLE, "string_array": Parameter.Type.STRING_ARRAY,
    "double_array": Parameter.Type.DOUBLE_ARRAY,
}
# run-time changeable parameter -> PipelineConfig field
_DYNAMIC = {
    "estimator.enabled": "estimator_enabled", "alignment.max_odom_age_s": "max_odom_age_s",
    "alignment.max_imu_age_s": "max_imu_age_s", "alignment.max_measurement_age_s": "max_measurement_age_s",
    "limits.max_wheel_speed_radps": "max_wheel_speed_radps", "limits.max_effort_nm": "max_effort_nm",
    "limits.max_body_speed_mps": "max_body_speed_mps", "limits.max_yaw_rate_radps": "max_yaw_rate_radps",
    "limits.max_tilt_rad": "max_tilt_rad", "limits.max_wheel_load_n": "max_wheel_load_n",
    "diagnostics.warning_period_s": "warning_period_s",
    "diagnostics.stale_after_s": "stale_after_s",
}


class ParameterValueError(ValueError):
    """A node parameter has a bad value (message names it)."""


def _descriptor(spec: Any) -> ParameterDescriptor:
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = f"one of {list(spec.choices)}"
    if spec.type in ("double", "double_array"):
        d.dynamic_typing = True  # integers in a params file are accepted for doubles (checked by the pipeline)
    elif spec.type == "integer" and spec.low is not None and spec.high is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
    if spec.type == "double" and spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high),
                                                     step=0.0)]
    return d


def _model_dirs() -> list[str]:
    """Where a relative model.file is looked up: the working directory, then the package's config/."""
    dirs = [os.getcwd()]
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(os.path.join(get_package_share_directory("terramech_ros"), "config"))
    except Exception:  # noqa: BLE001 - no ament index
        pass
    return dirs


def _qos(depth: int, reliability: str) -> QoSProfile:
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_LAST, depth=int(depth),
        reliability=QoSReliabilityPolicy.RELIABLE if reliability == "reliable" else QoSReliabilityPolicy.BEST_EFFORT,
        durability=QoSDurabilityPolicy.VOLATILE)


class TerramechNode(Node):
    """rclpy node around :class:`terramech_core.pipeline.Pipeline` (see module doc)."""

    def __init__(self, node_name: str = "terramech_node", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        values = self._declare()
        try:
            self.params = check_parameters(values)
            self.config = PipelineConfig.from_parameters(values, base_dir=_model_dirs())
        except PipelineConfigError as exc:
            raise ParameterValueError(str(exc)) from exc
        p = self.params
        self.pipeline = Pipeline(self.config)
        self.T = RclpyTypes()
        names = self.config.wheel_names
        self.frames = [p["frames.contact"].format(wheel=w) for w in names]
        self.base_frame = p["frames.base"]
        qin = _qos(p["qos.input_depth"], p["qos.input_reliability"])
        qout = _qos(p["qos.output_depth"], p["qos.output_reliability"])
        try:
            self.pub_wrench = [self.create_publisher(WrenchStamped, p["topics.wrench"].format(wheel=w), qout)
                               for w in names]
            self.pub_state = [self.create_publisher(WheelTerrainState, p["topics.wheel_state"].format(wheel=w), qout)
                              for w in names]
            self.pub_soil = self.create_publisher(SoilEstimate, p["topics.soil_estimate"], qout)
            self.pub_diag = self.create_publisher(DiagnosticArray, p["topics.diagnostics"], 10)
            self.sub_joint = self.create_subscription(JointState, p["topics.joint_states"], self._on_joint, qin)
            self.sub_odom = self.create_subscription(Odometry, p["topics.odom"], self._on_odom, qin) \
                if p["topics.odom"] else None
            self.sub_imu = self.create_subscription(Imu, p["topics.imu"], self._on_imu, qin) if p["topics.imu"] else None
            self.sub_meas = self.create_subscription(WheelMeasurement, p["topics.wheel_measurements"],
                                                     self._on_measurement, qin) \
                if p["topics.wheel_measurements"] else None
        except (ValueError, TypeError, rclpy.exceptions.InvalidTopicNameException) as exc:
            raise ParameterValueError(f"invalid topic name in parameters topics.*: {exc}") from exc
        # outputs published as CDR bytes (rclpy's publish_raw: no message conversion), packed per sample
        # by precompiled structs: the messages fill_wheel_msgs / soil_msg would give (rclpy's serialisation,
        # with zero alignment padding, i.e. also the bytes replay writes; tests/test_node_cdr.py)
        self._wheel_pubs = [pub for pair in zip(self.pub_wrench, self.pub_state) for pub in pair]
        # the packed layout comes from the .msg definitions rosbags reads; checked once against the message
        # classes rclpy uses (a different build of terramech_msgs would differ): else typed messages
        self._wrench_msgs = [wrench_msg(self.T, 0, f, 0.0, 0.0, 0.0) for f in self.frames]
        self._state_msgs = [WheelTerrainState(wheel=w, header=Header(frame_id=f)) for w, f in zip(names, self.frames)]
        try:
            bag_types = RosbagsTypes()
            self._packer = WheelCdrPacker(names, self.frames, self.T.regime_unknown, bag_types)
            self._soil_encoder = SoilEstimateEncoder(self.base_frame, bag_types)
            problem = check_packed(self._packer, self._wrench_msgs, self._state_msgs, self.T.regime_unknown) \
                or check_packed_soil(self._soil_encoder, self.T, self.base_frame)
        except Exception as exc:  # noqa: BLE001 - e.g. definitions rosbags cannot parse: typed messages still work
            problem = f"no packed message layout ({type(exc).__name__}: {exc})"
        self._packed = not problem
        if problem:
            self.get_logger().error(f"publishing typed messages (slower): {problem}")
        self.received = {"joint_states": 0, "odom": 0, "imu": 0, "wheel_measurements": 0}
        self.published = 0
        self.timer = self.create_timer(self.config.diagnostics_period_s, self._on_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f"terramech node: wheels {list(names)}, model {self.config.model_source}, inputs "
            f"{p['topics.joint_states']}, {p['topics.odom'] or '-'}, {p['topics.imu'] or '-'}, "
            f"{p['topics.wheel_measurements'] or '-'}; "
            f"use_sim_time={self.get_parameter('use_sim_time').value}")

    # ---------------------------------------------------------------------------------- parameters
    def _declare(self) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for spec in PARAMETERS:
            desc = _descriptor(spec)
            empty_array = spec.type.endswith("_array") and not spec.default
            try:
                if empty_array and desc.dynamic_typing:  # no default, any numeric type: unset unless given
                    param = self.declare_parameter(spec.name, None, desc)
                elif empty_array:  # no default: declare by type (value unset unless given)
                    param = self.declare_parameter(spec.name, _TYPES[spec.type], desc)
                else:
                    param = self.declare_parameter(spec.name, spec.default, desc)
            except rclpy.exceptions.InvalidParameterTypeException as exc:
                raise ParameterValueError(f"parameter {spec.name!r} has the wrong type: {exc}") from exc
            except rclpy.exceptions.InvalidParameterValueException as exc:
                raise ParameterValueError(f"parameter {spec.name!r}: {exc}") from exc
            v = param.value
            if v is None:
                v = []
            elif isinstance(v, tuple | list) or hasattr(v, "tolist"):
                v = list(v.tolist() if hasattr(v, "tolist") else v)
            values[spec.name] = v
        return values

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for prm in params:
            if prm.name == "use_sim_time":
                continue
            spec = PARAMETER_INDEX.get(prm.name)
            if spec is None:
                return SetParametersResult(successful=False, reason=f"unknown parameter {prm.name!r}")
            if spec.read_only:
                return SetParametersResult(successful=False, reason=f"parameter {prm.name!r} is read-only")
            try:
                v = check_parameters({prm.name: prm.value})[prm.name]
            except PipelineConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            if prm.name in _DYNAMIC:
                changes[_DYNAMIC[prm.name]] = v
        if changes:
            try:
                self.pipeline.update_settings(**changes)
            except PipelineConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # ----------------------------------------------------------------------------------- callbacks
    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_joint(self, msg: JointState) -> None:
        self.received["joint_states"] += 1
        stamp, names, vel, eff = joint_state_args(msg)
        res = self.pipeline.on_joint_state(stamp, names, vel, eff, recv_ns=self._now())
        self._publish(res)

    def _on_odom(self, msg: Odometry) -> None:
        self.received["odom"] += 1
        stamp, vx, vy, wz = odometry_args(msg)
        self._publish(self.pipeline.on_odometry(stamp, vx, vy, wz, recv_ns=self._now()))

    def _on_imu(self, msg: Imu) -> None:
        self.received["imu"] += 1
        stamp, q, a = imu_args(msg)
        self._publish(self.pipeline.on_imu(stamp, q, a, recv_ns=self._now()))

    def _on_measurement(self, msg: WheelMeasurement) -> None:
        self.received["wheel_measurements"] += 1
        stamp, wheel, z, w = wheel_measurement_args(msg)
        self._publish(self.pipeline.on_wheel_measurement(stamp, wheel, z, recv_ns=self._now(), load_n=w))

    def _publish(self, res: StepResult) -> None:
        wb = res.wheels
        if len(wb) and self._packed:
            pubs = self._wheel_pubs
            for row in self._packer.pack(wb):
                for pub, data in zip(pubs, row):
                    pub.publish(data)
                self.published += 1
        elif len(wb):
            unknown = self.T.regime_unknown
            for row in range(len(wb)):
                for i in range(len(wb.wheel_names)):
                    wm, sm = self._wrench_msgs[i], self._state_msgs[i]
                    fill_wheel_msgs(wm, sm, wb, row, i, unknown)
                    self.pub_wrench[i].publish(wm)
                    self.pub_state[i].publish(sm)
                self.published += 1
        for rec in res.soil:
            self.pub_soil.publish(self._soil_encoder.encode_one(rec) if self._packed
                                  else soil_msg(self.T, rec, self.base_frame))
        for w in res.warnings:
            self._log_warning(w)

    def _log_warning(self, w: WarningRecord) -> None:
        more = f" ({w.suppressed} more since the last report)" if w.suppressed else ""
        self.get_logger().warning(f"{w.message}{more} [{w.key}]")

    def _on_diagnostics(self) -> None:
        self.pub_diag.publish(diagnostics_msg(self.T, self.pipeline.diagnostics(self._now())))


def tune_gc() -> None:
    """Latency: move the start-up objects (modules, tables, messages) out of the garbage collector's
    generations (gc.freeze), so that its periodic full collections stay short (they scan only what the
    callbacks allocate)."""
    import gc

    gc.collect()
    gc.freeze()


def main(argv: list[str] | None = None) -> int:
    """Console script: ``terramech_node --ros-args --params-file PARAMS.yaml``."""
    args = sys.argv if argv is None else argv
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = TerramechNode()
        tune_gc()
        rclpy.spin(node)
    except ParameterValueError as exc:
        rclpy.logging.get_logger("terramech_node").error(f"invalid parameters: {exc}")
        code = 2
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
