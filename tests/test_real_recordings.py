"""Replay of the shipped real recordings (data/real): WVU Pathfinder (GPS-derived odometry) and
BorealTC (no odometry). Reads only data/real (copies with their licences), never ../shared."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "data" / "real"
WHEELS = ("fl", "fr", "rl", "rr")


def test_real_data_ship_licence_attribution_and_fit_size() -> None:
    for d in ("wvu_pathfinder", "borealtc"):
        folder = REAL / d
        assert (folder / "SOURCE.md").exists()
        assert (folder / "LICENSE").exists() or (folder / "README.upstream.md").exists()
        size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
        assert size < 10 * 1024 * 1024, (d, size)
    assert "MIT" in (REAL / "wvu_pathfinder" / "LICENSE").read_text() or \
        "Permission is hereby granted" in (REAL / "wvu_pathfinder" / "LICENSE").read_text()
    assert "CC0" in (REAL / "borealtc" / "README.upstream.md").read_text()


@pytest.fixture(scope="module")
def wvu(tmp_path_factory):
    from terramech_ros.replay import replay

    out = tmp_path_factory.mktemp("wvu")
    return replay(REAL / "wvu_pathfinder" / "s5t1", REAL / "wvu_pathfinder" / "params.yaml", out / "o",
                  progress=False, plots=False)


def test_wvu_node_slip_matches_gps_derived_slip(wvu) -> None:
    """The node's slip (causal, message by message) agrees with the GPS-derived reference slip
    (non-causal interpolation of the same GPS speed at the wheel stamps): docs/real_recordings.md."""
    s = wvu.summary
    assert s["messages_read"] == {"joint_states": 1770, "odom": 1770, "imu": 44249}
    ref = np.genfromtxt(REAL / "wvu_pathfinder" / "s5t1_reference_slip.csv", delimiter=",", names=True)
    for w in WHEELS:
        d = np.genfromtxt(wvu.out_dir / f"wheel_{w}.csv", delimiter=",", names=True)
        assert d.size == ref.size == 1770
        both = d["slip_valid"].astype(bool) & ref[f"valid_{w}"].astype(bool)
        assert both.sum() > 1200
        diff = d["slip"][both] - ref[f"slip_{w}"][both]
        assert np.sqrt(np.mean(diff ** 2)) < 0.05, w
        assert np.corrcoef(d["slip"][both], ref[f"slip_{w}"][both])[0, 1] > 0.99, w
        # while rolling, the slip is small on this terrain (GPS-limited: interquartile range ~ +-0.13)
        moving = both & (np.abs(d["wheel_speed_radps"]) * 0.11 > 0.3)
        assert abs(np.median(d["slip"][moving])) < 0.08, w


def test_wvu_outputs_finite_and_observable(wvu) -> None:
    s = wvu.summary
    assert s["slip_observable"] and not s["bag_truncated"]
    for w in WHEELS:
        rows = list(csv.DictReader((wvu.out_dir / f"wheel_{w}.csv").read_text().splitlines()))
        vals = np.array([[float(r[k]) for k in ("slip", "sinkage_m", "load_N", "drawbar_pull_N",
                                                 "torque_predicted_Nm")] for r in rows])
        assert np.all(np.isfinite(vals))
        assert s["wheels"][w]["torque_residual_rms_nm"] is None  # no torque in the recording


@pytest.mark.parametrize("run", ["sandy_loam_01", "sandy_loam_03", "snow_01"])
def test_borealtc_slip_unobservable_node_stays_up(run, tmp_path) -> None:
    from terramech_ros.replay import replay

    res = replay(REAL / "borealtc" / run, REAL / "borealtc" / "params.yaml", tmp_path / "o", progress=False,
                 plots=False)
    s = res.summary
    assert s["messages_read"]["joint_states"] > 200 and s["messages_read"]["odom"] == 0
    assert s["messages_read"]["imu"] > 3000
    assert s["slip_observable"] is False
    assert any("/odom" in w and "not in bag" in w for w in s["warnings"]["bag"])
    assert "odometry.no_odometry" in s["warnings"]["pipeline"]
    od = next(d for d in s["final_diagnostics"] if d["name"] == "terramech: odometry")
    assert od["level"] == 2 and "slip unobservable" in od["message"]
    for w in WHEELS:
        v = s["wheels"][w]
        assert v["samples"] == s["messages_read"]["joint_states"]  # served every sample
        assert v["slip_valid_fraction"] == 0.0 and "NO_ODOMETRY" in v["flags_seen"]
        assert 0.0 < v["mean_sinkage_m"] < 0.05  # loads and static sinkage still served


def test_borealtc_in_the_node() -> None:
    """The rclpy node fed a BorealTC run stays up and publishes a state per wheel and sample."""
    pytest.importorskip("rclpy")
    from node_harness import Harness, imu_msg, joint_msg, params_from_file

    from terramech_ros.bag_reader import BagReader, ImuSample, JointStateSample

    h = Harness(params_from_file(REAL / "borealtc" / "params.yaml"))
    try:
        n = 0
        with BagReader(REAL / "borealtc" / "snow_01", {"joint_states": "/joint_states", "imu": "/imu"}) as rd:
            for k, smp in enumerate(rd.samples()):
                if isinstance(smp, JointStateSample):
                    h.feed("joint_states", joint_msg(smp.stamp_ns, smp.names, smp.velocity, smp.effort))
                    n += 1
                elif isinstance(smp, ImuSample) and k % 5 == 0:
                    h.feed("imu", imu_msg(smp.stamp_ns, smp.orientation, smp.linear_acceleration))
                if n >= 60:
                    break
        h.drain(n)
        assert all(len(h.out[f"state/{w}"]) == n for w in WHEELS)
        assert not any(m.slip_valid for m in h.out["state/fl"])
        d = h.diagnostics_now()
        od = next(s for s in d.status if s.name == "terramech: odometry")
        assert od.level in (b"\x02", b"\x03") and "unobservable" in od.message
    finally:
        h.close()
