"""Checks shared by the simulators' sensor-noise specs (:class:`.single_wheel.SensorNoise`,
:class:`.rover.RoverNoise`): every field is a standard deviation, finite and >= 0."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any


def check_deviations(spec: Any) -> None:
    """ValueError naming the first field of the dataclass ``spec`` that is not a finite value >= 0."""
    for f in fields(spec):
        v = getattr(spec, f.name)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{type(spec).__name__}.{f.name} must be a finite standard deviation >= 0, got {v!r}")


def check_scale(scale: float) -> None:
    """ValueError unless the noise ``scale`` of a ``typical()`` spec is finite and >= 0."""
    if not (math.isfinite(scale) and scale >= 0):
        raise ValueError(f"noise scale must be >= 0, got {scale!r}")
