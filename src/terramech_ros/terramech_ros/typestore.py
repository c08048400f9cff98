"""rosbags typestore: ROS 2 Jazzy message types plus the terramech_msgs interfaces.

The terramech_msgs definitions are read, in this order, from
1. the installed package: ``<prefix>/share/terramech_msgs/msg/*.msg`` for each prefix of
   ``AMENT_PREFIX_PATH`` (colcon / ROS install) -- what a deployed system uses;
2. the source tree next to this package (``src/terramech_msgs/msg``), when run from the repository;
3. the copies embedded below (kept identical to src/terramech_msgs/msg by a test).
The typestore is cached; :func:`msg_source` tells where the definitions came from.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any

MSG_PACKAGE = "terramech_msgs"
MSG_NAMES = ("WheelTerrainState", "SoilEstimate", "WheelMeasurement")
WHEEL_TERRAIN_STATE = "terramech_msgs/msg/WheelTerrainState"
SOIL_ESTIMATE = "terramech_msgs/msg/SoilEstimate"
WHEEL_MEASUREMENT = "terramech_msgs/msg/WheelMeasurement"
#: WheelTerrainState regime codes (the .msg constants; kinematics uses DRIVING=1, SKIDDING=-1, STANDSTILL=0)
REGIME_STANDSTILL, REGIME_DRIVING, REGIME_SKIDDING = 0, 1, 2

#: verbatim copies of src/terramech_msgs/msg/*.msg (fallback when neither the installed package nor
#: the source tree is found)
EMBEDDED_MSGS: dict[str, str] = {
    "WheelTerrainState": """# Per-wheel terramechanics state (terramech). SI units. Contact frame per REP-103 (x forward, z up).
uint8 REGIME_STANDSTILL=0
uint8 REGIME_DRIVING=1
uint8 REGIME_SKIDDING=2
uint8 REGIME_UNKNOWN=3        # slip unobservable (no usable ground speed)
std_msgs/Header header
string wheel
float64 slip                 # signed: + driving (1 - v/(r w)), - skidding (-(1 - r w/v)); 0 when invalid
bool slip_valid
uint8 regime
float64 ground_speed_mps     # longitudinal speed of the wheel centre over ground
float64 wheel_speed_radps
float64 sinkage_m
bool sinkage_measured
float64 entry_angle_rad
float64 exit_angle_rad       # rear contact angle (negative = behind the axle)
float64 load_n               # normal load on the wheel
float64 drawbar_pull_n
float64 torque_predicted_nm  # soil resistance torque about the axle predicted by the model
float64 torque_measured_nm
bool torque_measured_valid
float64 torque_residual_nm   # measured - predicted (0 when not measured)
bool model_valid             # false when the model could not be evaluated (e.g. no equilibrium)
""",
    "SoilEstimate": """# Online soil parameter estimate (terramech). SI units.
uint8 STATUS_NO_DATA=0
uint8 STATUS_INSUFFICIENT_EXCITATION=1
uint8 STATUS_CONVERGING=2
uint8 STATUS_CONVERGED=3
uint8 STATUS_DIVERGED=4
std_msgs/Header header
float64 cohesion_pa
float64 friction_angle_rad
float64 cohesion_ci95_pa           # half-width of the 95 % interval
float64 friction_angle_ci95_rad
float64[4] covariance              # row-major 2x2 covariance of [cohesion_pa, tan(friction_angle)]
float64 sand_stiffness_pa_per_m    # K_sigma of the linear skid model; 0 when not estimated
bool sand_stiffness_valid
uint32 sample_count
float64 excitation                 # identifiability measure (min eigenvalue of the normalised information matrix)
bool sinkage_inferred              # true when sinkage was inferred from load and pressure-sinkage law
uint8 status
string status_message
""",
    "WheelMeasurement": """# Measured per-wheel sinkage and/or normal load (testbed or rover sensors; input of terramech). SI units.
std_msgs/Header header
string wheel                 # wheel name as configured (wheels.names)
float64 sinkage_m  # NaN: not measured
float64 load_n  # NaN: not measured
""",
}


class TypestoreError(RuntimeError):
    """The terramech_msgs definitions could not be parsed or registered (the message names the source)."""


def _candidate_dirs() -> list[tuple[Path, str]]:
    out: list[tuple[Path, str]] = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            out.append((Path(prefix) / "share" / MSG_PACKAGE / "msg", "installed"))
    # src/terramech_ros/terramech_ros/typestore.py -> src/terramech_msgs/msg
    out.append((Path(__file__).resolve().parents[2] / MSG_PACKAGE / "msg", "source tree"))
    return out


def msg_definitions() -> tuple[dict[str, str], str]:
    """({name: .msg text}, source description) for the terramech_msgs types."""
    for d, kind in _candidate_dirs():
        if all((d / f"{n}.msg").is_file() for n in MSG_NAMES):
            return {n: (d / f"{n}.msg").read_text() for n in MSG_NAMES}, f"{kind}: {d}"
    return dict(EMBEDDED_MSGS), "embedded copy in terramech_ros.typestore"


@lru_cache(maxsize=1)
def _build() -> tuple[Any, str]:
    from rosbags.typesys import Stores, get_types_from_msg
    from rosbags.typesys import get_typestore as _rosbags_typestore

    store = _rosbags_typestore(Stores.ROS2_JAZZY)
    texts, source = msg_definitions()
    types: dict[str, Any] = {}
    for name, text in texts.items():
        try:
            types.update(get_types_from_msg(text, f"{MSG_PACKAGE}/msg/{name}"))
        except Exception as exc:  # rosbags raises its own parse errors
            raise TypestoreError(f"cannot parse {MSG_PACKAGE}/msg/{name} ({source}): {exc}") from exc
    try:
        store.register(types)
    except Exception as exc:
        raise TypestoreError(f"cannot register {MSG_PACKAGE} types ({source}): {exc}") from exc
    return store, source


def get_typestore() -> Any:
    """The rosbags ``Typestore`` with ROS 2 Jazzy types and terramech_msgs registered (cached)."""
    return _build()[0]


def msg_source() -> str:
    """Where the terramech_msgs definitions of :func:`get_typestore` came from."""
    return _build()[1]


def message_class(msgtype: str) -> Any:
    """The rosbags message class of ``msgtype`` (e.g. "sensor_msgs/msg/JointState"); KeyError names it."""
    store = get_typestore()
    try:
        return store.types[msgtype]
    except KeyError:
        raise KeyError(
            f"message type {msgtype!r} is not in the typestore (ROS 2 Jazzy + {MSG_PACKAGE})"
        ) from None


__all__ = [
    "EMBEDDED_MSGS",
    "MSG_NAMES",
    "REGIME_DRIVING",
    "REGIME_SKIDDING",
    "REGIME_STANDSTILL",
    "SOIL_ESTIMATE",
    "WHEEL_MEASUREMENT",
    "WHEEL_TERRAIN_STATE",
    "TypestoreError",
    "get_typestore",
    "message_class",
    "msg_definitions",
    "msg_source",
]
