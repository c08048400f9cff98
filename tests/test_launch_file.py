"""The shipped launch file, run without launch_ros (not installable from PyPI, DESIGN.md).

``launch`` and ``launch_ros`` are replaced by small stand-ins that record what the launch file asks
for; the recorded Node action is turned into the command line launch_ros would run (executable,
arguments, then ``--ros-args -r __node:=NAME -r __ns:=NS --params-file FILE -p use_sim_time:=...``),
and that command is started for real: the node must come up under the namespace, with the parameter
file of the launch argument, use_sim_time as given, and stop cleanly on SIGINT.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")
ament = pytest.importorskip("ament_index_python.packages")

ROOT = Path(__file__).resolve().parents[1]


class _Config:
    """Stand-in of launch.substitutions.LaunchConfiguration."""

    def __init__(self, name: str) -> None:
        self.name = name


class _Argument:
    """Stand-in of launch.actions.DeclareLaunchArgument."""

    def __init__(self, name: str, default_value: str | None = None, description: str = "") -> None:
        self.name, self.default_value, self.description = name, default_value, description


class _Value:
    """Stand-in of launch_ros.parameter_descriptions.ParameterValue."""

    def __init__(self, value: Any, value_type: type | None = None) -> None:
        self.value, self.value_type = value, value_type


class _Node:
    """Stand-in of launch_ros.actions.Node: keeps its keyword arguments."""

    def __init__(self, **kwargs: Any) -> None:
        self.kwargs = kwargs


class _Description:
    def __init__(self, entities: list[Any]) -> None:
        self.entities = entities


def _load_launch_file(monkeypatch: pytest.MonkeyPatch) -> _Description:
    mods = {"launch": {"LaunchDescription": _Description}, "launch.actions": {"DeclareLaunchArgument": _Argument},
            "launch.substitutions": {"LaunchConfiguration": _Config}, "launch_ros": {},
            "launch_ros.actions": {"Node": _Node}, "launch_ros.parameter_descriptions": {"ParameterValue": _Value}}
    for name, attrs in mods.items():
        mod = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(mod, k, v)
        monkeypatch.setitem(sys.modules, name, mod)
    share = Path(ament.get_package_share_directory("terramech_ros"))
    path = share / "launch" / "terramech.launch.py"
    spec = importlib.util.spec_from_file_location("terramech_launch", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _command(desc: _Description, overrides: dict[str, str]) -> list[str]:
    """The command line launch_ros would build for the description's one Node, with launch
    arguments ``overrides`` (the rest at their declared defaults)."""
    args = {e.name: e.default_value for e in desc.entities if isinstance(e, _Argument)}
    unknown = set(overrides) - set(args)
    assert not unknown, f"launch file does not declare {unknown}"
    args.update(overrides)

    def sub(v: Any) -> str:
        if isinstance(v, _Config):
            assert v.name in args, f"LaunchConfiguration {v.name!r} has no DeclareLaunchArgument"
            return str(args[v.name])
        return str(v)

    (node,) = [e for e in desc.entities if isinstance(e, _Node)]
    kw = node.kwargs
    exe = shutil.which(kw["executable"])
    if exe is None:
        pytest.skip(f"{kw['executable']} console script not installed (source scripts/env.sh)")
    cmd = [exe] + [sub(a) for a in kw.get("arguments", [])] + ["--ros-args", "-r", f"__node:={kw['name']}"]
    ns = sub(kw.get("namespace", ""))
    if ns:
        cmd += ["-r", f"__ns:=/{ns.lstrip('/')}"]
    for p in kw.get("parameters", []):
        if isinstance(p, dict):
            for k, v in p.items():
                val = sub(v.value) if isinstance(v, _Value) else sub(v)
                if isinstance(v, _Value) and v.value_type is bool:
                    assert val.lower() in ("true", "false"), f"{k}: {val!r} is not a bool"
                    val = val.lower()
                cmd += ["-p", f"{k}:={val}"]
        else:
            cmd += ["--params-file", sub(p)]
    return cmd


def test_launch_file_declares_what_it_uses(monkeypatch) -> None:
    desc = _load_launch_file(monkeypatch)
    declared = {e.name for e in desc.entities if isinstance(e, _Argument)}
    assert declared == {"params_file", "use_sim_time", "namespace", "log_level"}
    (node,) = [e for e in desc.entities if isinstance(e, _Node)]
    assert node.kwargs["package"] == "terramech_ros"
    assert node.kwargs["executable"] == "terramech_node"  # a console script of setup.py
    default = next(e.default_value for e in desc.entities if isinstance(e, _Argument) and e.name == "params_file")
    assert Path(default).is_file() and Path(default).read_text() == (ROOT / "config" / "granite.yaml").read_text()


def _topics(ns: str, timeout: float = 20.0) -> set[str]:
    """Topic names seen under ``ns`` by a probe node of this process (DDS discovery)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    probe = rclpy.create_node("launch_probe", context=ctx)
    try:
        end = time.monotonic() + timeout
        seen: set[str] = set()
        while time.monotonic() < end:
            seen = {n for n, _t in probe.get_topic_names_and_types() if n.startswith(ns)}
            if f"{ns}/terramech/soil_estimate" in seen or any(n.endswith("/rr/state") for n in seen):
                break
            time.sleep(0.2)
        return seen
    finally:
        probe.destroy_node()
        ctx.try_shutdown()


def test_launch_command_starts_the_node(monkeypatch, tmp_path) -> None:
    """The command of ``ros2 launch terramech_ros terramech.launch.py namespace:=rover1 use_sim_time:=true
    params_file:=config/cmu_testbed.yaml`` starts the node with those settings."""
    from node_harness import read_until

    desc = _load_launch_file(monkeypatch)
    params = ROOT / "config" / "cmu_testbed.yaml"
    cmd = _command(desc, {"namespace": "rover1", "use_sim_time": "True", "params_file": str(params)})
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=tmp_path)
    try:
        out = read_until(p, "terramech node: wheels")
        assert "terramech node: wheels ['wheel']" in out and "use_sim_time=True" in out, out
        assert "[rover1.terramech_node]" in out, out
        topics = _topics("/rover1")
        assert any(t.startswith("/rover1/terramech/") for t in topics), (topics, out)
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=20) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=10)


def test_launch_bad_bool_argument_is_refused(monkeypatch) -> None:
    desc = _load_launch_file(monkeypatch)
    with pytest.raises(AssertionError, match="not a bool"):
        _command(desc, {"use_sim_time": "maybe"})
