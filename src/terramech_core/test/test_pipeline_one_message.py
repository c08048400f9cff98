"""The node's one-message paths (Pipeline._joint_one, _odom_one, _imu_one) give what the chunk path gives.

Two pipelines see the same stream one message at a time, one with ``one_message_path`` (the node's
default), one without (every message a chunk of one through Pipeline.process, the replay code). The
streams mix ordinary messages with every kind of bad input, gaps that make odometry and attitude
stale, time resets and wheel measurements (good, bad, unknown wheel), on several vehicles (one and two wheel geometries, with
and without wheel inertia, tilt source none, speed_eps 0). Flags, validity, regimes, warnings,
diagnostics and the estimator's updates must be identical; numbers equal to round-off (the scalar path
uses math's cos/sin where the chunk path uses numpy's).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_pipeline import GRANITE, MS, S
from test_pipeline import JOINTS as JOINTS4

from terramech_core.pipeline import Pipeline, PipelineConfig, StepResult
from terramech_core.presets import SOILS, soil_preset

JOINTS6 = [f"{w}_j" for w in ("fl", "fr", "ml", "mr", "rl", "rr")]
SIX_TWO_GEOMETRIES = {
    "wheels.names": ["fl", "fr", "ml", "mr", "rl", "rr"], "wheels.joints": JOINTS6,
    "wheels.x": [0.4, 0.4, 0.0, 0.0, -0.4, -0.4], "wheels.y": [0.3, -0.3, 0.3, -0.3, 0.3, -0.3],
    "wheels.radius": [0.1, 0.1, 0.12, 0.12, 0.1, 0.1], "wheels.width": [0.1, 0.1, 0.12, 0.12, 0.1, 0.1],
    "wheels.velocity_scale": [1.0, 1.0, 1.0, 1.0, -1.0, 1.0], "wheels.effort_scale": [1.0, 1.0, 0.0, 1.0, 1.0, 2.0],
    "vehicle.mass_kg": 80.0, "vehicle.com_z": 0.1, "model.soil_preset": "dry_sand",
    "estimator.wheel_inertia_kg_m2": 0.02,
}
CASES = {
    "granite": GRANITE,
    "six_two_geometries": SIX_TWO_GEOMETRIES,
    "no_tilt_no_eps": {**GRANITE, "tilt.source": "none", "kinematics.speed_eps_mps": 0.0,
                       "estimator.sample_period_s": 0.0},
}
FLOATS = ("slip", "ground_speed_mps", "lateral_speed_mps", "wheel_speed_radps", "sinkage_m", "entry_angle_rad",
          "exit_angle_rad", "load_n", "drawbar_pull_n", "torque_predicted_nm", "torque_measured_nm",
          "torque_residual_nm")
EXACT = ("stamp_ns", "seq", "recv_ns", "slip_valid", "regime", "flags", "sinkage_measured", "load_measured",
         "torque_measured_valid", "model_valid")
GARBAGE = [math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0]


def _stream(rng: np.random.Generator, joints: list[str], n: int, measurements: bool,
            wheels: tuple[str, ...] = ("fl", "fr", "rl", "rr")) -> list[tuple[str, tuple]]:
    """Messages in arrival order: (kind, args) with receive time = the stamp unless noted."""
    ev: list[tuple[str, tuple]] = []
    t = 3 * S
    k = len(joints)
    for i in range(n):
        t += int(rng.choice([5, 5, 5, 5, 10, 400, 1500])) * MS  # gaps: stale odometry / attitude
        if rng.random() < 0.01:
            t -= 3 * S  # a time reset (bag loop)
        recv = t
        u = rng.random()
        if u < 0.2:
            vx, vy, wz = 0.4 * math.sin(i / 30) + 0.1, 0.02 * rng.normal(), 0.3 * math.sin(i / 11)
            if rng.random() < 0.05:
                vx = float(rng.choice(GARBAGE))
            if rng.random() < 0.05:
                vx = vy = wz = 0.0
            if rng.random() < 0.03:
                wz = 100.0  # absurd yaw rate
            ev.append(("odom", (t if rng.random() > 0.03 else 0, vx, vy, wz, recv)))  # some unstamped
        elif u < 0.35:
            p = 0.2 * math.sin(i / 40)
            q = (0.0, math.sin(p / 2), 0.0, math.cos(p / 2)) if rng.random() < 0.7 else None
            a = (9.81 * math.sin(p), 0.3, 9.81 * math.cos(p)) if rng.random() < 0.8 else (math.nan,) * 3
            if rng.random() < 0.05:
                q = (0.5, 0.5, 0.5, 0.9)  # not a unit quaternion
            elif rng.random() < 0.03:
                q = (0.0, math.sin(0.75), 0.0, math.cos(0.75))  # pitch 1.5 rad: absurd tilt
            elif rng.random() < 0.03:
                q, a = None, (0.0, 0.0, 30.0)  # accelerating: no tilt information
            if rng.random() < 0.03:
                t_imu = t - 10 * MS  # backwards
                ev.append(("imu", (t_imu, q, a, recv)))
                continue
            ev.append(("imu", (t, q, a, recv)))
        elif measurements and u < 0.38:
            w = [*wheels, "zz"][int(rng.integers(0, len(wheels) + 1))]
            ev.append(("meas", (t, w, float(rng.choice([0.01, 0.02, math.nan, -1.0])),
                                float(rng.choice([100.0, math.nan, 1e9])), recv)))
        else:
            names = list(joints)
            vel = [float(v) for v in 5.0 + 2.0 * np.sin(i / 25 + np.arange(k)) + 0.05 * rng.normal(size=k)]
            eff: list[float] = [float(v) for v in 1.0 + 0.5 * rng.normal(size=k)]
            stamp = t
            r = rng.random()
            if r < 0.03:
                vel[int(rng.integers(0, k))] = float(rng.choice(GARBAGE))
            elif r < 0.06:
                eff[int(rng.integers(0, k))] = float(rng.choice(GARBAGE))
            elif r < 0.08:
                eff = []
            elif r < 0.10:
                names = names[:-1]
                vel, eff = vel[:-1], eff[:-1]
            elif r < 0.11:
                names = [*names, "extra_j"]
                vel, eff = [*vel, 1.0], [*eff, 0.0]
            elif r < 0.12:
                vel = vel[:-1]
            elif r < 0.13:
                stamp = 0  # unstamped: receive time used
            elif r < 0.15:
                stamp = t - 20 * MS  # backwards
            elif r < 0.16 and ev:
                stamp = next((a[0] for kd, a in reversed(ev) if kd == "joint"), t)  # duplicate
            elif r < 0.2:
                vel = [0.0] * k  # standing wheels
            elif r < 0.22:
                vel = [-v for v in vel]  # reversing
            ev.append(("joint", (stamp, names, vel, eff, recv)))
    return ev


def _feed(p: Pipeline, kind: str, a: tuple) -> StepResult:
    if kind == "joint":
        return p.on_joint_state(a[0], a[1], a[2], a[3], recv_ns=a[4])
    if kind == "odom":
        return p.on_odometry(a[0], a[1], a[2], a[3], recv_ns=a[4])
    if kind == "imu":
        return p.on_imu(a[0], a[1], a[2], recv_ns=a[3])
    return p.on_wheel_measurement(a[0], a[1], a[2], recv_ns=a[4], load_n=a[3])


def _same(got: StepResult, ref: StepResult, where: str) -> None:
    g, r = got.wheels, ref.wheels
    assert len(g) == len(r), where
    for f in EXACT:
        np.testing.assert_array_equal(getattr(g, f), getattr(r, f), err_msg=f"{where} {f}")
        assert getattr(g, f).dtype == getattr(r, f).dtype, f"{where} {f} dtype"
    for f in FLOATS:
        a, b = getattr(g, f), getattr(r, f)
        assert a.shape == b.shape and a.dtype == b.dtype == np.float64, f"{where} {f}"
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=f"{where} {f}")
    assert got.warnings == ref.warnings, where
    assert [(s.stamp_ns, s.seq, s.recv_ns, s.status, s.sample_count, s.valid) for s in got.soil] == \
        [(s.stamp_ns, s.seq, s.recv_ns, s.status, s.sample_count, s.valid) for s in ref.soil], where
    for sg, sr in zip(got.soil, ref.soil):
        for f in ("cohesion_pa", "friction_angle_rad", "excitation", "sand_stiffness_pa_per_m"):
            assert getattr(sg, f) == pytest.approx(getattr(sr, f), rel=1e-9, abs=1e-9), f"{where} soil {f}"


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("measurements", [False, True])
def test_one_message_path_equals_chunk_path(case: str, seed: int, measurements: bool) -> None:
    params = CASES[case]
    used = _compare(params, _stream(np.random.default_rng(seed), list(params["wheels.joints"]), 700, measurements))
    # the comparison covers both paths of every stream, warnings and estimator updates
    assert used["joint"] * 0.3 < used["fast"] < used["joint"], used
    for kind, fast_key in (("odom", "fast_odom"), ("imu", "fast_imu")):
        assert used[kind] * 0.3 < used[fast_key] <= used[kind], used
    assert used["soil"] > 3 and used["warnings"] > 10, used


def _compare(params: dict, events: list[tuple[str, tuple]]) -> dict[str, int]:
    """Feed ``events`` to a pipeline with and one without the one-message path; every result must agree."""
    fast = Pipeline(PipelineConfig.from_parameters(params))
    slow = Pipeline(PipelineConfig.from_parameters(params))
    slow.one_message_path = False
    used = {"fast": 0, "joint": 0, "states": 0, "soil": 0, "warnings": 0, "odom": 0, "fast_odom": 0, "imu": 0,
            "fast_imu": 0}
    def counting(method, key: str):
        def call(*a, **k):
            used[key] += 1
            return method(*a, **k)
        return call

    for name, key in (("_joint_one", "fast"), ("_odom_one", "fast_odom"), ("_imu_one", "fast_imu")):
        setattr(fast, name, counting(getattr(fast, name), key))
    for i, (kind, a) in enumerate(events):
        rf, rs = _feed(fast, kind, a), _feed(slow, kind, a)
        _same(rf, rs, f"event {i} ({kind})")
        used["states"] += len(rs.wheels)
        used["soil"] += len(rs.soil)
        used["warnings"] += len(rs.warnings)
        if kind in ("joint", "odom", "imu"):
            used[kind] += 1
        if i % 97 == 0:
            now = a[-1]
            assert fast.diagnostics(now) == slow.diagnostics(now), f"diagnostics after event {i}"
    return used


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 7), two_sizes=st.booleans(), soil=st.sampled_from(sorted(SOILS)),
       geometry=st.sampled_from(["wong_reece", "seed001"]), criterion=st.sampled_from(["mohr_coulomb", "modified"]),
       law=st.sampled_from(["bekker", "reece"]), rear=st.sampled_from([0.0, 0.3, 1.0]),
       tilt=st.sampled_from(["imu", "none"]), eps=st.sampled_from([0.0, 0.02]), inertia=st.sampled_from([0.0, 0.05]),
       estimator=st.booleans(), seed=st.integers(0, 2**16))
def test_one_message_path_on_random_vehicles(n: int, two_sizes: bool, soil: str, geometry: str, criterion: str,
                                             law: str, rear: float, tilt: str, eps: float, inertia: float,
                                             estimator: bool, seed: int) -> None:
    """Other wheel counts, layouts, sizes, scales, soils and model options: the paths still agree."""
    rng = np.random.default_rng(seed)
    if law == "reece" and soil_preset(soil).k_c_prime is None:
        law = "bekker"  # the preset has no Reece coefficients
    names = [f"w{i}" for i in range(n)]
    radius = [0.1 + (0.05 * (i % 2) if two_sizes else 0.0) for i in range(n)]
    params = {
        "wheels.names": names, "wheels.joints": [f"{w}_joint" for w in names],
        "wheels.x": [float(v) for v in rng.uniform(-0.6, 0.6, n)], "wheels.y": [float(v) for v in rng.uniform(-0.4, 0.4, n)],
        "wheels.radius": radius, "wheels.width": [0.5 * r + 0.05 for r in radius],
        "wheels.velocity_scale": [float(v) for v in rng.choice([1.0, -1.0, 0.5], n)],
        "wheels.effort_scale": [float(v) for v in rng.choice([1.0, 0.0, 2.0], n)],
        "vehicle.mass_kg": float(rng.uniform(5.0, 40.0) * n), "vehicle.com_z": float(rng.uniform(0.0, 0.3)),
        "model.soil_preset": soil, "model.geometry": geometry, "model.shear_criterion": criterion,
        "model.pressure_sinkage": law, "model.rear_angle_ratio": rear, "tilt.source": tilt,
        "kinematics.speed_eps_mps": eps, "estimator.wheel_inertia_kg_m2": inertia, "estimator.enabled": estimator,
    }
    used = _compare(params, _stream(rng, list(params["wheels.joints"]), 160, bool(seed % 2), tuple(names)))
    assert used["fast"] > 0 and used["fast_odom"] > 0 and used["fast_imu"] > 0, used


def test_one_message_path_is_taken_for_ordinary_messages() -> None:
    """An ordinary stream (fresh odometry and attitude, all joints, efforts) never leaves the fast path, also
    with a measured sinkage and load (used while fresh), and a bad message leaves it for that message only."""
    p = Pipeline(PipelineConfig.from_parameters(GRANITE))
    taken = []
    orig = p._joint_one
    p._joint_one = lambda *a, **k: taken.append(1) or orig(*a, **k)  # type: ignore[method-assign]
    t = 5 * S
    for i in range(200):
        t += 5 * MS
        if i % 2 == 0:
            p.on_odometry(t, 0.3, 0.0, 0.0)
            p.on_imu(t, (0.0, 0.0, 0.0, 1.0), None)
        if i == 100:
            p.on_wheel_measurement(t, "fl", 0.012, load_n=150.0)
        r = p.on_joint_state(t, JOINTS4, [3.5] * 4, [1.0] * 4)
        assert len(r.wheels) == 1 and r.wheels.slip_valid.all()
        fresh = 100 <= i < 200 and t - (5 * S + 101 * 5 * MS) <= 0.5 * S  # alignment.max_measurement_age_s
        assert r.wheels.sinkage_measured[0].tolist() == [fresh, False, False, False], i
        assert r.wheels.load_measured[0].tolist() == [fresh, False, False, False], i
        if fresh:
            assert r.wheels.sinkage_m[0, 0] == 0.012 and r.wheels.load_n[0, 0] == 150.0
    assert len(taken) == 200
    p.on_joint_state(t + 5 * MS, JOINTS4[:3], [3.5] * 3, [1.0] * 3)  # a wheel missing: the chunk path
    assert len(taken) == 200
    p.on_joint_state(t + 10 * MS, JOINTS4, [3.5] * 4, [1.0] * 4)
    assert len(taken) == 201
