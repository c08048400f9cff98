"""Robot descriptions for the simulators: the PIAP GRANITE of seed 001 (Table 2) and a CMU testbed wheel.

A :class:`RobotSpec` holds what the four-wheel longitudinal model of seed 001 section 2 needs: geometry,
masses, inertias, tyre parameters, the terramechanics options, and the drive units (speed controller +
first-order motor lag; seed 001 says only that "the dynamics of the drive units" of paper [17] are in
the model, so the controller gains and the lag here are our assumption, chosen for a well-damped loop).
Robot files (YAML, ``--robot FILE``) use the keys of :func:`robot_to_dict`; unknown keys are an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..params import ModelOptions, Wheel

WHEEL_NAMES = (
    "front_left_wheel_joint",
    "front_right_wheel_joint",
    "rear_left_wheel_joint",
    "rear_right_wheel_joint",
)


def _positive(owner: str, name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"{owner}.{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")


@dataclass(frozen=True)
class DriveUnit:
    """Wheel drive: PI speed controller on w_d - w, torque limit, first-order motor lag
    tau dT/dt = T_cmd - T (assumed values; seed 001 refers to paper [17] for the drive model)."""

    kp: float = 1.0  # N m s/rad
    ki: float = 10.0  # N m/rad
    time_constant: float = 0.02  # s
    max_torque: float = 15.0  # N m
    max_speed: float = 14.0  # rad/s (seed 001 sec. 3: maximum wheel speed of the GRANITE)

    def __post_init__(self) -> None:
        for name in ("kp", "time_constant", "max_torque", "max_speed"):
            _positive("DriveUnit", name, getattr(self, name))
        _positive("DriveUnit", "ki", self.ki, allow_zero=True)


@dataclass(frozen=True)
class RobotSpec:
    """Four-wheeled, non-steered robot in longitudinal motion (seed 001 section 2, Fig. 1b, Table 2).

    wheelbase L, track W [m]; wheel radius r_i and width b_i (Wheel); body mass m_0 and wheel mass m_i
    [kg]; mass centre (x_CM, z_CM) in the robot frame R (origin mid-wheelbase at axle height, x forward,
    z up) [m]; wheel spin inertia I_Wy and body pitch inertia I_CMy [kg m^2]; tyre radial stiffness
    k_r [N/m] and damping c_t [N s/m] (F_c = c_t dz0/dt, seed 001 step 7).
    """

    name: str
    wheelbase: float
    track: float
    wheel: Wheel
    body_mass: float
    wheel_mass: float
    x_cm: float
    z_cm: float
    wheel_inertia: float
    pitch_inertia: float
    tire_stiffness: float
    tire_damping: float
    options: ModelOptions = field(default_factory=ModelOptions)
    drive: DriveUnit = field(default_factory=DriveUnit)
    wheel_names: tuple[str, ...] = WHEEL_NAMES
    #: add the drive torques' reaction on the body to eq 6 (seed 001 eq 6 as printed omits it)
    drive_reaction: bool = True
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("wheelbase", "track", "body_mass", "wheel_inertia", "pitch_inertia", "tire_stiffness"):
            _positive("RobotSpec", name, getattr(self, name))
        for name in ("wheel_mass", "z_cm", "tire_damping"):
            _positive("RobotSpec", name, getattr(self, name), allow_zero=True)
        if not (math.isfinite(self.x_cm) and abs(self.x_cm) < self.wheelbase / 2):
            raise ValueError(
                f"RobotSpec.x_cm must lie between the axles (|x_cm| < L/2 = {self.wheelbase / 2}), "
                f"got {self.x_cm!r}"
            )
        if len(self.wheel_names) != 4:
            raise ValueError(
                f"RobotSpec.wheel_names must name 4 wheels (FL, FR, RL, RR), got {self.wheel_names!r}"
            )
        for name in ("radius", "width"):
            v = getattr(self.wheel, name)
            if not isinstance(v, int | float):
                raise ValueError(f"RobotSpec.wheel.{name} must be a scalar, got {v!r}")

    @property
    def total_mass(self) -> float:
        """m_R = m_0 + 4 m_i (seed 001 eq 4)."""
        return self.body_mass + 4.0 * self.wheel_mass

    @property
    def lever_arms(self) -> tuple[float, float]:
        """(x_f, x_b) = (L/2 - x_CM, -L/2 - x_CM) (seed 001, below eq 7)."""
        return self.wheelbase / 2 - self.x_cm, -self.wheelbase / 2 - self.x_cm

    def static_loads(self, g: float = 9.80665) -> tuple[float, float]:
        """Static normal load per front wheel and per rear wheel [N] on level ground."""
        xf, xb = self.lever_arms
        total = self.total_mass * g
        rear_axle = total * xf / (xf - xb)
        return (total - rear_axle) / 2.0, rear_axle / 2.0

    def with_wheel(self, *, radius_scale: float = 1.0, width_scale: float = 1.0) -> RobotSpec:
        """The robot with wheels scaled (seed 001 sec. 3: width -50 %, diameter +50 %)."""
        _positive("with_wheel", "radius_scale", radius_scale)
        _positive("with_wheel", "width_scale", width_scale)
        w = self.wheel.with_(radius=self.wheel.radius * radius_scale, width=self.wheel.width * width_scale)
        tag = []
        if radius_scale != 1.0:
            tag.append(f"r x{radius_scale:g}")
        if width_scale != 1.0:
            tag.append(f"b x{width_scale:g}")
        return replace(self, wheel=w, name=self.name + (" (" + ", ".join(tag) + ")" if tag else ""))

    def with_(self, **changes: Any) -> RobotSpec:
        return replace(self, **changes)


#: PIAP GRANITE, seed 001 Table 2 (double wheels b = 2 x 0.064 m). Terramechanics per seed 001 sec. 2-3:
#: depth z(theta) = max(z0 - r(1 - cos theta), 0) (eq 9), theta_2 = 0.4 theta_1 (k_theta2 = 0.4).
#: Seed 001 eq 11 caps the shear at mu_s sigma, but mu_s is not tabulated: plain Mohr-Coulomb here.
GRANITE = RobotSpec(
    name="PIAP GRANITE",
    wheelbase=0.425,
    track=0.59,
    wheel=Wheel(radius=0.0965, width=2 * 0.064, name="granite_double_wheel"),
    body_mass=36.54,
    wheel_mass=1.64,
    x_cm=-0.012,
    z_cm=0.06,
    wheel_inertia=0.016,
    pitch_inertia=0.51,
    tire_stiffness=40000.0,
    tire_damping=1000.0,
    options=ModelOptions(geometry="seed001", rear_angle_ratio=0.4),
    source="seed 001 Table 2 (PIAP GRANITE, double wheels); drive units assumed (see DriveUnit)",
)

#: CMU Robomechanics Lab single-wheel testbed, smooth wheel (data/cmu_single_wheel/SOURCE.md: radius
#: 0.058 m, width 0.05 m as stated upstream; carriage speed 10 mm/s).
CMU_TESTBED_WHEEL = Wheel(radius=0.058, width=0.05, name="cmu_smooth_wheel")
CMU_CARRIAGE_SPEED = 0.010

ROBOTS: dict[str, RobotSpec] = {"granite": GRANITE}

_ROBOT_KEYS = {
    "name",
    "wheelbase_m",
    "track_m",
    "wheel",
    "body_mass_kg",
    "wheel_mass_kg",
    "x_cm_m",
    "z_cm_m",
    "wheel_inertia_kg_m2",
    "pitch_inertia_kg_m2",
    "tire_stiffness_N_m",
    "tire_damping_N_s_m",
    "model",
    "drive",
    "wheel_names",
    "drive_reaction",
    "source",
    "base",
}
_DRIVE_KEYS = {"kp", "ki", "time_constant_s", "max_torque_Nm", "max_speed_radps"}


def robot_to_dict(robot: RobotSpec) -> dict[str, Any]:
    """YAML structure of a robot (SI, unit-suffixed keys)."""
    o = robot.options
    return {
        "name": robot.name,
        "wheelbase_m": robot.wheelbase,
        "track_m": robot.track,
        "wheel": {
            "radius_m": float(robot.wheel.radius),
            "width_m": float(robot.wheel.width),
            "name": robot.wheel.name,
        },
        "body_mass_kg": robot.body_mass,
        "wheel_mass_kg": robot.wheel_mass,
        "x_cm_m": robot.x_cm,
        "z_cm_m": robot.z_cm,
        "wheel_inertia_kg_m2": robot.wheel_inertia,
        "pitch_inertia_kg_m2": robot.pitch_inertia,
        "tire_stiffness_N_m": robot.tire_stiffness,
        "tire_damping_N_s_m": robot.tire_damping,
        "model": {
            "theta_m_a0": o.theta_m_a0,
            "theta_m_a1": o.theta_m_a1,
            "rear_angle_ratio": o.rear_angle_ratio,
            "geometry": o.geometry,
            "shear_criterion": o.shear_criterion,
            "pressure_sinkage": o.pressure_sinkage,
            "n_nodes": int(o.n_nodes),
        },
        "drive": {
            "kp": robot.drive.kp,
            "ki": robot.drive.ki,
            "time_constant_s": robot.drive.time_constant,
            "max_torque_Nm": robot.drive.max_torque,
            "max_speed_radps": robot.drive.max_speed,
        },
        "wheel_names": list(robot.wheel_names),
        "drive_reaction": robot.drive_reaction,
        "source": robot.source,
    }


def robot_from_dict(data: dict[str, Any], path: str = "<dict>") -> RobotSpec:
    """Build a robot from its YAML structure; ``base: granite`` starts from a preset and overrides."""
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a robot file is a mapping, got {type(data).__name__}")
    extra = sorted(set(data) - _ROBOT_KEYS)
    if extra:
        raise ValueError(f"{path}: unknown robot key {extra[0]!r} (allowed: {sorted(_ROBOT_KEYS)})")
    base = data.get("base")
    merged = robot_to_dict(get_robot(str(base))) if base is not None else {}
    for k, v in data.items():
        if k in ("wheel", "model", "drive") and isinstance(v, dict) and k in merged:
            merged[k] = {**merged[k], **v}
        elif k != "base":
            merged[k] = v
    missing = sorted(
        (_ROBOT_KEYS - {"name", "model", "drive", "wheel_names", "drive_reaction", "source", "base"})
        - set(merged)
    )
    if missing:
        raise ValueError(f"{path}: missing robot key {missing[0]!r} (or give base: granite)")
    w = merged["wheel"]
    bad = sorted(set(w) - {"radius_m", "width_m", "name"})
    if bad:
        raise ValueError(f"{path}: unknown key wheel.{bad[0]!r} (allowed: radius_m, width_m, name)")
    d = merged.get("drive") or {}
    bad = sorted(set(d) - _DRIVE_KEYS)
    if bad:
        raise ValueError(f"{path}: unknown key drive.{bad[0]!r} (allowed: {sorted(_DRIVE_KEYS)})")
    try:
        drive = DriveUnit(
            **{
                k2: float(d[k1])
                for k1, k2 in (
                    ("kp", "kp"),
                    ("ki", "ki"),
                    ("time_constant_s", "time_constant"),
                    ("max_torque_Nm", "max_torque"),
                    ("max_speed_radps", "max_speed"),
                )
                if k1 in d
            }
        )
        options = ModelOptions(**(merged.get("model") or {}))
        return RobotSpec(
            name=str(merged.get("name", Path(path).stem)),
            wheelbase=float(merged["wheelbase_m"]),
            track=float(merged["track_m"]),
            wheel=Wheel(
                radius=float(w["radius_m"]), width=float(w["width_m"]), name=str(w.get("name", "wheel"))
            ),
            body_mass=float(merged["body_mass_kg"]),
            wheel_mass=float(merged["wheel_mass_kg"]),
            x_cm=float(merged["x_cm_m"]),
            z_cm=float(merged["z_cm_m"]),
            wheel_inertia=float(merged["wheel_inertia_kg_m2"]),
            pitch_inertia=float(merged["pitch_inertia_kg_m2"]),
            tire_stiffness=float(merged["tire_stiffness_N_m"]),
            tire_damping=float(merged["tire_damping_N_s_m"]),
            options=options,
            drive=drive,
            wheel_names=tuple(merged.get("wheel_names", WHEEL_NAMES)),
            drive_reaction=bool(merged.get("drive_reaction", True)),
            source=str(merged.get("source", path)),
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from exc


def load_robot(path: str | Path) -> RobotSpec:
    """Read a robot file (YAML)."""
    from ..model_file import read_yaml

    return robot_from_dict(read_yaml(path, "robot", ValueError), str(Path(path)))


def get_robot(name_or_path: str) -> RobotSpec:
    """A preset (``granite``) or a robot file."""
    key = name_or_path.strip().lower()
    if key in ROBOTS:
        return ROBOTS[key]
    p = Path(name_or_path)
    if p.suffix.lower() in (".yaml", ".yml") or p.exists():
        return load_robot(p)
    raise ValueError(f"unknown robot {name_or_path!r}: use one of {sorted(ROBOTS)} or a robot YAML file")


__all__ = [
    "CMU_CARRIAGE_SPEED",
    "CMU_TESTBED_WHEEL",
    "GRANITE",
    "ROBOTS",
    "WHEEL_NAMES",
    "DriveUnit",
    "RobotSpec",
    "get_robot",
    "load_robot",
    "robot_from_dict",
    "robot_to_dict",
]
