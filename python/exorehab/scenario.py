"""Scenarios: the conditions of a trial, as validated data (a dict, a TOML
file, or keyword arguments). Unknown fields and bad values raise
``ValueError`` (pydantic's ``ValidationError``) naming the field.

Fields left at None take the robot's hardware defaults (see
docs/simulation.md and ``exorehab._core.robot_defaults``).
"""

from __future__ import annotations

import math
import pathlib
from typing import Annotated, Literal

from pydantic import Field

from exorehab.schema import Strict, load_toml

__all__ = ["Scenario", "Impulse", "ConstantWrench", "SineWrench", "AddedMass"]

Vec6 = Annotated[list[float], Field(min_length=6, max_length=6)]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class Impulse(Strict):
    """Half-sine force pulse of peak ``wrench`` [f; τ] (N, N·m, base axes) at ``frame``
    (default end effector) over [time, time + duration] (document 000: ≈20 N at ≈10 s)."""

    kind: Literal["impulse"] = "impulse"
    time: float = Field(ge=0)
    duration: float = Field(default=0.1, gt=0)
    wrench: Vec6
    frame: str | None = None


class ConstantWrench(Strict):
    """A constant ``wrench`` [f; τ] (N, N·m, base axes) at ``frame`` over [start, end] (s)."""

    kind: Literal["constant"] = "constant"
    start: float = Field(default=0.0, ge=0)
    end: float = Field(default=math.inf, allow_inf_nan=True, description="s; inf = until the trial ends")
    wrench: Vec6
    frame: str | None = None


class SineWrench(Strict):
    """``amplitude``·sin(2π·frequency·t) [f; τ] (N, N·m, base axes) at ``frame`` over [start, end] (s)."""

    kind: Literal["sine"] = "sine"
    start: float = Field(default=0.0, ge=0)
    end: float = Field(default=math.inf, allow_inf_nan=True, description="s; inf = until the trial ends")
    amplitude: Vec6
    frequency: float = Field(gt=0)
    frame: str | None = None


class AddedMass(Strict):
    """A point mass (document 001's added masses) at ``position`` in ``link``'s frame."""

    link: str
    mass_kg: float = Field(ge=0, le=50)
    position: Vec3 = [0.0, 0.0, 0.0]


class Scenario(Strict):
    """Conditions of a trial. Every field has a default; see the module docs."""

    # At least 1 Hz: below, a trial of a few seconds has no control step at all (1e-300 Hz ran one).
    control_rate_hz: float | None = Field(default=None, ge=1, le=100_000)
    plant_rate_hz: float | None = Field(default=None, ge=1, le=1_000_000)
    sensors: Literal["realistic", "ideal"] = "realistic"
    delay: bool = False
    perturbation: float = Field(default=0.0, ge=0, lt=1)
    payload_kg: float = Field(default=0.0, ge=0, le=50)
    added_masses: list[AddedMass] = []
    friction: bool = True
    end_stops: bool = True
    gravity_springs: bool | None = None
    drive_inertia: bool | None = None  # drive inertia the nominal model lacks (None = yes; ets_marse: wave generators)
    cable: bool | None = None
    actuator_lag_s: float | None = Field(default=None, ge=0, le=10)
    force_sensor: bool | None = None
    camera: bool = False
    position_noise_rad: float | None = Field(default=None, ge=0, le=0.1)
    locked_joints: list[str] = []
    return_spring: tuple[str, float] | None = None  # pneumatic robots: (joint, N·m/rad), e.g. ("shoulder_ie", 2.0)
    disturbances: list[Annotated[Impulse | ConstantWrench | SineWrench, Field(discriminator="kind")]] = []

    @classmethod
    def load(cls, source) -> Scenario:
        """From a Scenario, a dict, a TOML file path, or None (all defaults)."""
        if source is None:
            return cls()
        if isinstance(source, Scenario):
            return source
        if isinstance(source, dict):
            return cls.model_validate(source)
        if isinstance(source, (str, pathlib.Path)):
            return load_toml(cls, source, "scenario")
        raise ValueError(f"scenario: expected a Scenario, dict or TOML path, got {type(source).__name__}")

    def spec(self) -> dict:
        """Plain data for the compiled core."""
        d = self.model_dump()
        d["added_masses"] = [m.model_dump() for m in self.added_masses]
        d["disturbances"] = [x.model_dump() for x in self.disturbances]
        return d
