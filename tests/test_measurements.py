"""Measured per-wheel sinkage and load (terramech_msgs/WheelMeasurement): pipeline, node, replay.

A fresh measurement (within alignment.max_measurement_age_s of the joint state) replaces the sinkage
equilibrium (sinkage_measured, flag SINKAGE_MEASURED) and / or the static load (flag LOAD_MEASURED);
stale ones are ignored; bad ones (unknown wheel, non-finite, negative, absurd, empty) are warned,
diagnosed and ignored. The node and the replay of a bag carrying them give the same numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from terramech_core.pipeline import (
    EventBatch,
    ImuBatch,
    OdomBatch,
    Pipeline,
    PipelineConfig,
    WheelFlag,
    WheelStateBatch,
)

ROOT = Path(__file__).resolve().parents[1]
GRANITE = ROOT / "config" / "granite.yaml"
J = ["front_left_wheel_joint", "front_right_wheel_joint", "rear_left_wheel_joint", "rear_right_wheel_joint"]
WHEELS = ("fl", "fr", "rl", "rr")
MS = 1_000_000
S = 1_000_000_000
T0 = 1_000 * S
NUM_FIELDS = ("slip", "ground_speed_mps", "wheel_speed_radps", "sinkage_m", "entry_angle_rad", "exit_angle_rad",
              "load_n", "drawbar_pull_n", "torque_predicted_nm", "torque_measured_nm", "torque_residual_nm")
FIELDS = ("slip", "slip_valid", "regime", "sinkage_m", "sinkage_measured", "entry_angle_rad", "exit_angle_rad",
          "load_n", "drawbar_pull_n", "torque_predicted_nm", "torque_measured_nm", "torque_residual_nm", "model_valid")


def warned(warnings, fragment: str) -> bool:
    return any(fragment in w.key for w in warnings)


def finite(wb: WheelStateBatch) -> bool:
    return all(np.isfinite(getattr(wb, f)).all() for f in NUM_FIELDS)


@pytest.fixture(scope="module")
def config() -> PipelineConfig:
    return PipelineConfig.from_params_file(GRANITE)


def _prime(p: Pipeline, t: int) -> None:
    p.on_odometry(t, 0.5, 0.0, 0.0)
    p.on_imu(t, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 9.81))


# ------------------------------------------------------------------------------------------ pipeline
def test_measured_sinkage_and_load_used_when_fresh(config: PipelineConfig) -> None:
    ref = Pipeline(config)
    _prime(ref, T0)
    base = ref.on_joint_state(T0 + MS, J, [6.0] * 4, [1.0] * 4).wheels
    assert not base.sinkage_measured.any() and not base.load_measured.any()

    p = Pipeline(config)
    _prime(p, T0)
    p.on_wheel_measurement(T0, "fl", 0.01)
    p.on_wheel_measurement(T0, "rl", math.nan, load_n=150.0)
    p.on_wheel_measurement(T0, "fr", 0.012, load_n=20.0)
    wb = p.on_joint_state(T0 + MS, J, [6.0] * 4, [1.0] * 4).wheels
    assert wb.sinkage_measured[0].tolist() == [True, True, False, False]
    assert wb.load_measured[0].tolist() == [False, True, True, False]
    np.testing.assert_allclose(wb.sinkage_m[0, :2], [0.01, 0.012], rtol=1e-12)
    np.testing.assert_allclose(wb.load_n[0, 1:3], [20.0, 150.0], rtol=0, atol=0)
    assert wb.load_n[0, 0] == base.load_n[0, 0] and wb.load_n[0, 3] == base.load_n[0, 3]
    assert wb.flags[0, 0] & WheelFlag.SINKAGE_MEASURED and not wb.flags[0, 0] & WheelFlag.LOAD_MEASURED
    assert wb.flags[0, 2] & WheelFlag.LOAD_MEASURED and not wb.flags[0, 2] & WheelFlag.SINKAGE_MEASURED
    # rl: the equilibrium at the measured load (a larger load sinks deeper and resists more)
    assert wb.load_n[0, 2] > base.load_n[0, 2]
    assert wb.sinkage_m[0, 2] > base.sinkage_m[0, 2] and wb.torque_predicted_nm[0, 2] > base.torque_predicted_nm[0, 2]
    # sinkage and load are separate: a later message with only a load keeps the measured sinkage
    p.on_wheel_measurement(T0 + 100 * MS, "fl", math.nan, load_n=90.0)
    wb = p.on_joint_state(T0 + 101 * MS, J, [6.0] * 4, [1.0] * 4).wheels
    assert wb.sinkage_measured[0, 0] and wb.load_measured[0, 0] and wb.load_n[0, 0] == 90.0
    # stale (older than alignment.max_measurement_age_s = 0.5 s): not used any more
    p.on_odometry(T0 + 2 * S, 0.5, 0.0, 0.0)
    p.on_imu(T0 + 2 * S, (0.0, 0.0, 0.0, 1.0), None)
    wb = p.on_joint_state(T0 + 2 * S + MS, J, [6.0] * 4, [1.0] * 4).wheels
    assert not wb.sinkage_measured.any() and not wb.load_measured.any()
    np.testing.assert_allclose(wb.load_n, base.load_n, rtol=1e-12)
    assert not any(f & (WheelFlag.SINKAGE_MEASURED | WheelFlag.LOAD_MEASURED) for f in wb.flags[0])


BAD = [
    # (name, wheel, sinkage, load, warning key fragment)
    ("unknown_wheel", "zz", 0.01, 50.0, "measurement.unknown_wheel"),
    ("negative_sinkage", "fl", -0.01, math.nan, "measurement.fl.bad_sinkage"),
    ("inf_sinkage", "fl", math.inf, math.nan, "measurement.fl.bad_sinkage"),
    ("absurd_sinkage", "fr", 5.0, math.nan, "measurement.fr.bad_sinkage"),
    ("negative_load", "rl", math.nan, -3.0, "measurement.rl.bad_load"),
    ("inf_load", "rl", math.nan, -math.inf, "measurement.rl.bad_load"),
    ("absurd_load", "rr", math.nan, 1e12, "measurement.rr.bad_load"),
    ("empty", "rr", math.nan, math.nan, "measurement.rr.empty"),
]


@pytest.mark.parametrize("name, wheel, z, w, key", BAD, ids=[b[0] for b in BAD])
def test_bad_measurement_warned_diagnosed_ignored(config: PipelineConfig, name, wheel, z, w, key) -> None:
    p = Pipeline(config)
    _prime(p, T0)
    ref = p.on_joint_state(T0 + MS, J, [6.0] * 4, [1.0] * 4).wheels
    res = p.on_wheel_measurement(T0 + 2 * MS, wheel, z, load_n=w)
    assert warned(res.warnings, key), [x.key for x in res.warnings]
    # rate limited: the same again within diagnostics.warning_period_s gives no second warning
    assert not p.on_wheel_measurement(T0 + 3 * MS, wheel, z, load_n=w).warnings
    wb = p.on_joint_state(T0 + 4 * MS, J, [6.0] * 4, [1.0] * 4).wheels
    assert finite(wb) and not wb.sinkage_measured.any() and not wb.load_measured.any()
    np.testing.assert_allclose(wb.load_n, ref.load_n, rtol=1e-12)
    d = p.diagnostics(T0 + 5 * MS)
    st = next(s for s in d.statuses if s.name == "terramech: wheel measurements")
    assert st.level == 1 and dict(st.values)["accepted_total"] == "0", (st.message, st.values)
    assert next(s for s in d.statuses if s.name == "terramech: pipeline").level == 1


def test_limit_is_a_runtime_setting(config: PipelineConfig) -> None:
    p = Pipeline(config)
    _prime(p, T0)
    p.update_settings(max_wheel_load_n=100.0)
    assert warned(p.on_wheel_measurement(T0, "fl", load_n=150.0).warnings, "bad_load")
    assert not p.on_joint_state(T0 + MS, J, [6.0] * 4, [1.0] * 4).wheels.load_measured.any()


def _event_list(rng: np.random.Generator) -> list[tuple[str, tuple]]:
    ev: list[tuple[str, tuple]] = []
    t = T0
    for k in range(400):
        t += 5 * MS
        if k % 2 == 0:
            ev.append(("odom", (t, 0.5 + 0.2 * math.sin(k / 30), 0.0, 0.1 * math.sin(k / 17))))
        if k % 4 == 1:
            ev.append(("imu", (t, (0.0, math.sin(0.05 * math.sin(k / 50)), 0.0, math.cos(0.05 * math.sin(k / 50))))))
        if k % 7 == 3 and not 150 < k < 300:  # a gap: stale measurements in between
            w = WHEELS[k % 4]
            z = 0.005 + 0.01 * rng.random() if rng.random() < 0.7 else math.nan
            load = 40.0 + 80.0 * rng.random() if rng.random() < 0.6 else math.nan
            if rng.random() < 0.1:
                z = -1.0  # bad
            if rng.random() < 0.05:
                w = "nope"
            ev.append(("meas", (t, w, z, load)))
        vel = [6.0 + 0.5 * math.sin(k / 9 + i) for i in range(4)]
        ev.append(("joint", (t + MS, vel, [1.0 + 0.1 * i for i in range(4)])))
    return ev


def test_batched_equals_per_message(config: PipelineConfig) -> None:
    """One code path: a chunk of messages gives the same numbers as the messages one at a time."""
    ev = _event_list(np.random.default_rng(3))
    one = Pipeline(config)
    parts = []
    for kind, a in ev:
        if kind == "odom":
            one.on_odometry(*a)
        elif kind == "imu":
            one.on_imu(a[0], a[1], None)
        elif kind == "meas":
            one.on_wheel_measurement(a[0], a[1], a[2], load_n=a[3])
        else:
            parts.append(one.on_joint_state(a[0], J, a[1], a[2]).wheels)
    ref = WheelStateBatch.concat(parts)
    assert ref.sinkage_measured.any() and ref.load_measured.any() and not ref.load_measured.all()

    p = Pipeline(config)
    seq = np.arange(1, len(ev) + 1)
    sel = {k: [i for i, (kind, _a) in enumerate(ev) if kind == k] for k in ("odom", "imu", "meas", "joint")}
    o = [ev[i][1] for i in sel["odom"]]
    ob = OdomBatch(seq[sel["odom"]], np.array([x[0] for x in o]), np.array([x[0] for x in o]),
                   np.array([x[1] for x in o]), np.array([x[2] for x in o]), np.array([x[3] for x in o]))
    im = [ev[i][1] for i in sel["imu"]]
    q = np.array([x[1] for x in im])
    nan = np.full(len(im), np.nan)
    ib = ImuBatch(seq[sel["imu"]], np.array([x[0] for x in im]), np.array([x[0] for x in im]),
                  q[:, 0], q[:, 1], q[:, 2], q[:, 3], nan, nan, nan)
    me = [ev[i][1] for i in sel["meas"]]
    mst = [x[0] for x in me]
    mb = p.measurement_batch(seq[sel["meas"]], mst, mst, [x[1] for x in me], [x[2] for x in me], [x[3] for x in me])
    jo = [ev[i][1] for i in sel["joint"]]
    jst = [x[0] for x in jo]
    jb = p.joint_batch(seq[sel["joint"]], jst, jst, p.layout(J, 4, 4), np.array([x[1] for x in jo]),
                       np.array([x[2] for x in jo]))
    p._seq = len(ev)
    got = p.process(EventBatch(jb, ob, ib, mb)).wheels
    for f in ("stamp_ns", "flags", "sinkage_measured", "load_measured", "slip_valid", "model_valid"):
        np.testing.assert_array_equal(getattr(got, f), getattr(ref, f), err_msg=f)
    for f in NUM_FIELDS:
        np.testing.assert_allclose(getattr(got, f), getattr(ref, f), rtol=1e-13, atol=1e-13, err_msg=f)


# ---------------------------------------------------------------------------------------------- node
@pytest.fixture()
def mharness():
    pytest.importorskip("rclpy")
    from node_harness import Harness, params_from_file

    params = params_from_file(GRANITE) | {"topics.wheel_measurements": "/wheel_measurements"}
    h = Harness(params)
    yield h
    h.close()


def _drive(h, t0: int, n: int, meas=None) -> int:
    from node_harness import imu_msg, joint_msg, measurement_msg, odom_msg

    t = t0
    for k in range(n):
        t = t0 + k * 10 * MS
        h.feed("odom", odom_msg(t, 0.5))
        h.feed("imu", imu_msg(t, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 9.81)))
        for w, z, load in (meas or ()):
            h.feed("wheel_measurements", measurement_msg(t, w, z, load))
        h.feed("joint_states", joint_msg(t + MS, J, [6.5] * 4, [2.0] * 4))
    return t + MS


def test_node_uses_measured_sinkage_and_load(mharness) -> None:
    h = mharness
    assert h.node.sub_meas is not None
    _drive(h, T0, 3)
    t = _drive(h, T0 + 30 * MS, 3, meas=[("fl", 0.011, math.nan), ("rl", math.nan, 140.0), ("fr", 0.009, 30.0)])
    h.drain(6)
    st = {w: h.out[f"state/{w}"] for w in WHEELS}
    before = {w: st[w][2] for w in WHEELS}
    after = {w: st[w][-1] for w in WHEELS}
    assert not any(m.sinkage_measured for m in before.values())
    assert [after[w].sinkage_measured for w in WHEELS] == [True, True, False, False]
    assert after["fl"].sinkage_m == pytest.approx(0.011, rel=1e-12)
    assert after["fr"].sinkage_m == pytest.approx(0.009, rel=1e-12)
    assert after["rl"].load_n == 140.0 and after["fr"].load_n == 30.0
    assert after["rr"].load_n == pytest.approx(before["rr"].load_n, rel=1e-12)
    assert h.out["wrench/rl"][-1].wrench.force.z == 140.0
    assert after["rl"].sinkage_m > before["rl"].sinkage_m  # equilibrium at the (larger) measured load
    # stale: 1 s later without new measurements -> model sinkage and static loads again
    _drive(h, t + S, 2)
    h.drain(8)
    last = {w: h.out[f"state/{w}"][-1] for w in WHEELS}
    assert not any(m.sinkage_measured for m in last.values())
    for w in WHEELS:
        assert last[w].load_n == pytest.approx(before[w].load_n, rel=1e-12)
        assert last[w].sinkage_m == pytest.approx(before[w].sinkage_m, rel=1e-9)
    d = h.diagnostics_now()
    assert any(s.name == "terramech: wheel measurements" for s in d.status)


def test_node_bad_measurements_warned_never_nan(mharness) -> None:
    from test_node import all_outputs_finite, status

    h = mharness
    t = _drive(h, T0, 2)
    bad = [("zz", 0.01, 1.0), ("fl", -0.02, math.nan), ("fr", math.nan, math.inf), ("rl", math.nan, 1e15),
           ("rr", math.nan, math.nan), ("fl", math.nan, -5.0), ("rl", 3.0, math.nan)]
    _drive(h, t + 10 * MS, 3, meas=bad)
    h.drain(5)
    h.spin(0.2)
    keys = [w.key for w in h.warnings]
    for frag in ("unknown_wheel", "fl.bad_sinkage", "fr.bad_load", "rl.bad_load", "rr.empty", "fl.bad_load",
                 "rl.bad_sinkage"):
        assert sum(frag in k for k in keys) == 1, (frag, keys)  # warned once (rate limited)
    assert all(not m.sinkage_measured for w in WHEELS for m in h.out[f"state/{w}"])
    assert all_outputs_finite(h)
    d = h.diagnostics_now()
    st = status(d, "terramech: wheel measurements")
    assert st.level == b"\x01", (st.level, st.message)
    assert status(d, "terramech: pipeline").level == b"\x01"


# -------------------------------------------------------------------------------------- replay == node
def _write_bag(path: Path) -> Path:
    """2 s of a GRANITE-like rover at 50 Hz with measurements: fl sinkage, rl load, fr both, bad and
    unknown ones, and a gap (stale) between 0.8 s and 1.5 s."""
    from terramech_ros.replay import OutputBag
    from terramech_ros.typestore import get_typestore

    store = get_typestore()
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]

    def hdr(t, frame=""):
        s, n = divmod(int(t), S)
        return Header(stamp=Time(sec=s, nanosec=n), frame_id=frame)

    cov9, cov36 = np.zeros(9), np.zeros(36)
    out = OutputBag(path, "mcap", store)
    msgs: list[tuple[int, object, object]] = []
    try:
        c_js = out.add("/joint_states", "sensor_msgs/msg/JointState")
        c_od = out.add("/odom", "nav_msgs/msg/Odometry")
        c_im = out.add("/imu", "sensor_msgs/msg/Imu")
        c_me = out.add("/wheel_measurements", "terramech_msgs/msg/WheelMeasurement")
        rng = np.random.default_rng(5)
        for k in range(100):
            t = T0 + k * 20 * MS
            v = 0.3 + 0.2 * math.sin(k / 15)
            msgs.append((t + 100_000, c_od, T["nav_msgs/msg/Odometry"](
                header=hdr(t, "odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0)),
                    covariance=cov36),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
                    linear=V3(x=v, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.1)), covariance=cov36))))
            p = 0.05 * math.sin(k / 20)
            msgs.append((t + 200_000, c_im, T["sensor_msgs/msg/Imu"](
                header=hdr(t, "imu"), orientation=Q(x=0.0, y=math.sin(p / 2), z=0.0, w=math.cos(p / 2)),
                orientation_covariance=np.full(9, 1e-4), angular_velocity=V3(x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=cov9, linear_acceleration=V3(x=0.0, y=0.0, z=9.81),
                linear_acceleration_covariance=cov9)))
            if k % 5 == 0 and not 40 <= k < 75:
                for w, z, load in (("fl", 0.008 + 0.004 * rng.random(), math.nan),
                                   ("rl", math.nan, 90.0 + 30 * rng.random()),
                                   ("fr", 0.01, 60.0 + 10 * rng.random()),
                                   ("rr", -0.01 if k % 10 == 0 else math.nan, math.nan),
                                   ("nope", 0.01, 0.0)):
                    msgs.append((t + 300_000, c_me, T["terramech_msgs/msg/WheelMeasurement"](
                        header=hdr(t), wheel=w, sinkage_m=z, load_n=load)))
            wv = v / 0.0965 / 0.85
            msgs.append((t + 1_400_000, c_js, T["sensor_msgs/msg/JointState"](
                header=hdr(t + MS), name=list(J), position=np.zeros(4), velocity=np.array([wv, wv * 1.02, wv, wv]),
                effort=np.array([1.5, 1.6, 1.7, 1.8]))))
        for t, con, m in msgs:
            out.write(con, t, store.serialize_cdr(m, con.msgtype))
    finally:
        out.close()
    return path


def test_replay_with_measurements_matches_node(tmp_path) -> None:
    pytest.importorskip("rclpy")
    from node_harness import Harness, params_from_file
    from rover_bag_factory import write_params
    from test_replay import read_bag

    from terramech_ros.replay import replay

    bag = _write_bag(tmp_path / "bag")
    params = write_params(tmp_path / "params.yaml", **{"topics.wheel_measurements": "/wheel_measurements"})
    res = replay(bag, params, tmp_path / "out", progress=False, plots=False)
    s = res.summary
    assert s["messages_read"] == {"joint_states": 100, "odom": 100, "imu": 100, "wheel_measurements": 65}
    assert s["input_topics"]["wheel_measurements"] == "/wheel_measurements"
    assert any("unknown_wheel" in k for k in s["warnings"]["pipeline"])
    assert any("rr.bad_sinkage" in k for k in s["warnings"]["pipeline"])
    rec = read_bag(res.out_dir / "output_bag")

    h = Harness(params_from_file(params))
    try:
        n = h.feed_bag(bag, {"joint_states": "/joint_states", "odom": "/odom", "imu": "/imu",
                             "wheel_measurements": "/wheel_measurements"})
        h.drain(n)
        live = {w: list(h.out[f"state/{w}"]) for w in WHEELS}
    finally:
        h.close()
    assert n == 100
    measured = {}
    for w in WHEELS:
        ref = [m for _t, m in rec[f"/terramech/{w}/state"]]
        assert len(live[w]) == len(ref) == 100
        for f in FIELDS:
            a = np.array([getattr(m, f) for m in live[w]], dtype=float)
            b = np.array([getattr(m, f) for m in ref], dtype=float)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=f"{w}.{f}")
        measured[w] = np.array([m.sinkage_measured for m in ref])
    # fl, fr measured where fresh, not during the gap; rr's measurements are all bad
    assert measured["fl"].any() and not measured["fl"].all() and measured["fr"].any()
    assert not measured["rl"].any() and not measured["rr"].any()
    rl_load = np.array([m.load_n for _t, m in rec["/terramech/rl/state"]])
    assert ((rl_load >= 90.0) & (rl_load <= 120.0)).sum() > 30  # measured loads used
