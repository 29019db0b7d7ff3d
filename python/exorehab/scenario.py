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

from exorehab import _core
from exorehab.schema import Strict, load_toml

#: The plant's Runge–Kutta schemes, by name (the core's ``Integrator``).
PLANT_INTEGRATORS = tuple(_core.plant_integrators())

__all__ = ["Scenario", "PlantParameters", "Impulse", "ConstantWrench", "SineWrench", "AddedMass", "CALIBRATIONS"]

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


class PlantParameters(Strict):
    """The plant's parameters no document gives (ASSUMED robot defaults,
    docs/simulation.md), as a calibration sets them (``exorehab.calibration``);
    None keeps the robot's default. The core checks each against the robot
    (a cable parameter on a robot without cables is an error naming it)."""

    friction_scale: float | None = Field(default=None, ge=0, le=100, description="× every joint's friction")
    drive_inertia_scale: float | None = Field(
        default=None, ge=0, le=100, description="× the drive inertia the nominal model lacks (wave generators)"
    )
    quantization_scale: float | None = Field(default=None, ge=0, le=1000, description="× the position quantum")
    velocity_cutoff_hz: float | None = Field(
        default=None, ge=0.1, allow_inf_nan=True, description="Hz; the velocity differentiator's low-pass"
    )
    cable_stiffness_nm_rad: float | None = Field(default=None, ge=10, le=1e6, description="Bowden cables, N·m/rad")
    cable_backlash_rad: float | None = Field(default=None, ge=0, le=0.2, description="Bowden cables, total, rad")
    gravity_spring_fraction: float | None = Field(
        default=None, ge=0, le=1, description="share of the exoskeleton's gravity the balance springs cancel"
    )
    muscle_cable_friction: float | None = Field(
        default=None, ge=0, le=0.5, description="pneumatic muscles' cable friction, × the muscle torque"
    )
    harmonic_drive_stiffness_scale: float | None = Field(
        default=None,
        ge=0.01,
        le=100,
        description="ETS-MARSE: compliant harmonic drives, × the catalogue's stiffness (None: rigid, as published)",
    )
    harmonic_drive_lost_motion_rad: float | None = Field(
        default=None, ge=0, le=0.01, description="ETS-MARSE's compliant harmonic drives' lost motion, rad"
    )
    friction_time_constant_s: float | None = Field(
        default=None,
        ge=1e-5,
        le=0.1,
        description="smoothed Coulomb friction's time constant about zero velocity, s (the band "
        "ε = F_c·τ_f/M_ii; robot default: docs/simulation.md)",
    )


#: What ``calibration`` may name: the plant as the documents and the ASSUMED
#: defaults describe it, or with the robot's calibration file applied.
CALIBRATIONS = ("as_published", "calibrated")


class Scenario(Strict):
    """Conditions of a trial. Every field has a default; see the module docs."""

    # At least 1 Hz: below, a trial of a few seconds has no control step at all (1e-300 Hz ran one).
    control_rate_hz: float | None = Field(default=None, ge=1, le=100_000)
    plant_rate_hz: float | None = Field(default=None, ge=1, le=1_000_000)
    # The plant's explicit Runge–Kutta scheme (None: the robot's, docs/performance.md "Plant rate").
    plant_integrator: Literal[PLANT_INTEGRATORS] | None = None  # type: ignore[valid-type]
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
    plant: PlantParameters = PlantParameters()
    calibration: Literal["as_published", "calibrated"] = Field(
        default="as_published",
        description="'calibrated': the robot's calibration file (models/ROBOT.calibration.toml) fills every "
        "plant parameter and calibrated field this scenario leaves unset",
    )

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

    def resolved(self, robot: str) -> Scenario:
        """This scenario on ``robot``: with ``calibration = "calibrated"``, the
        robot's calibrated values wherever this scenario sets none."""
        if self.calibration == "as_published":
            return self
        from exorehab import calibration

        cal = calibration.load(robot).scenario
        plant = {**cal.plant.model_dump(exclude_unset=True), **self.plant.model_dump(exclude_unset=True)}
        top = {k: getattr(cal, k) for k in cal.model_fields_set if k != "plant" and k not in self.model_fields_set}
        return self.model_copy(update={**top, "plant": PlantParameters.model_validate(plant)})

    def spec(self, robot: str) -> dict:
        """Plain data for the compiled core, resolved for ``robot`` (:meth:`resolved`)."""
        scen = self.resolved(robot)
        d = scen.model_dump(exclude={"calibration"})
        d["added_masses"] = [m.model_dump() for m in scen.added_masses]
        d["disturbances"] = [x.model_dump() for x in scen.disturbances]
        return d
