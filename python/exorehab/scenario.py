"""Scenarios: the conditions of a trial, as validated data (a dict, a TOML
file, or keyword arguments). Unknown fields and bad values raise
``ValueError`` (pydantic's ``ValidationError``) naming the field.

Fields left at None take the robot's hardware defaults (see
docs/simulation.md and ``exorehab._core.robot_defaults``).
"""

from __future__ import annotations

import math
import pathlib
import tomllib
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

__all__ = ["Scenario", "Impulse", "ConstantWrench", "SineWrench", "AddedMass"]

Vec6 = Annotated[list[float], Field(min_length=6, max_length=6)]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


def load_toml(model: type[BaseModel], path, what: str):
    """Validate a TOML file into `model`; errors name the file (and pydantic the field)."""
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such {what} file")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from e
    for holder in [data, *data.get("entries", [])] if isinstance(data, dict) else []:
        if isinstance(holder, dict) and isinstance(holder.get("controllers"), list):
            holder["controllers"] = [_included(c, path) for c in holder["controllers"]]
    try:
        return model.model_validate(data)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e


def _included(entry, path: pathlib.Path):
    """A controller entry ``{ from = "FILE" }`` is FILE's (first) controller
    entry — a tuned-gains file written by ``exorehab tune`` — with the
    entry's other keys overriding it; FILE is relative to the including file."""
    if not isinstance(entry, dict) or "from" not in entry:
        return entry
    source = (path.parent / str(entry["from"])).resolve()
    if not source.exists():
        raise ValueError(f"{path}: controller from = {entry['from']!r}: no such file ({source})")
    try:
        found = tomllib.loads(source.read_text()).get("controllers", [])
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: controller from = {entry['from']!r}: not valid TOML: {e}") from e
    if not found:
        raise ValueError(f"{path}: controller from = {entry['from']!r}: the file has no [[controllers]] entry")
    merged = {**found[0], **{k: v for k, v in entry.items() if k != "from"}}
    if "provenance" not in entry:
        merged["provenance"] = f"{entry['from']}: {found[0].get('provenance', '')}".rstrip(": ")
    return merged


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Impulse(_Strict):
    """Half-sine force pulse of peak ``wrench`` [f; τ] (N, N·m, base axes) at ``frame``
    (default end effector) over [time, time + duration] (document 000: ≈20 N at ≈10 s)."""

    kind: Literal["impulse"] = "impulse"
    time: float = Field(ge=0)
    duration: float = Field(default=0.1, gt=0)
    wrench: Vec6
    frame: str | None = None


class ConstantWrench(_Strict):
    kind: Literal["constant"] = "constant"
    start: float = Field(default=0.0, ge=0)
    end: float = math.inf
    wrench: Vec6
    frame: str | None = None


class SineWrench(_Strict):
    kind: Literal["sine"] = "sine"
    start: float = Field(default=0.0, ge=0)
    end: float = math.inf
    amplitude: Vec6
    frequency: float = Field(gt=0)
    frame: str | None = None

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=True)


class AddedMass(_Strict):
    """A point mass (document 001's added masses) at ``position`` in ``link``'s frame."""

    link: str
    mass_kg: float = Field(ge=0, le=50)
    position: Vec3 = [0.0, 0.0, 0.0]


class Scenario(_Strict):
    """Conditions of a trial. Every field has a default; see the module docs."""

    control_rate_hz: float | None = Field(default=None, gt=0, le=100_000)
    plant_rate_hz: float | None = Field(default=None, gt=0, le=1_000_000)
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

    @field_validator("disturbances", mode="before")
    @classmethod
    def _default_kind(cls, v):
        return v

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
