"""Patients: the record as a form gives it (validated field by field, each
error naming its field), the virtual subject it makes for a simulated
session, and who may see it.

The checks are the simulator's own: sex, stature, body mass and side are
checked by building the ``exorehab.Subject`` the record describes, Ashworth
grades against ``subjects.ASHWORTH``, joints and ranges of motion against the
clinic's robot — one definition of what a valid person is.
"""

from __future__ import annotations

import datetime as dt

from pydantic import Field, model_validator
from sqlalchemy import Select, false, or_, select

from exorehab import robots, subjects
from exorehab.console.db import Patient, PatientAccess, Role, User
from exorehab.schema import Strict

#: Earliest birth year accepted: a patient of 126 and over is a typo.
EARLIEST_BIRTH_YEAR = 1900


class PatientRecord(Strict):
    """A patient as entered: pseudonymous (the clinic's id, never a name)."""

    pseudonym: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
    birth_year: int
    sex: str
    height_m: float
    mass_kg: float
    side: str = "right"
    diagnosis: str = Field(default="", max_length=2000)
    #: Modified Ashworth grade per joint of the robot.
    ashworth: dict[str, str] = {}
    #: [lower, upper] (rad) per joint of the robot, inside the robot's range.
    range_of_motion: dict[str, tuple[float, float]] = {}
    notes: str = Field(default="", max_length=10000)
    #: The clinic's robot, whose joints the per-joint fields name.
    robot: str = "ets_marse"

    @model_validator(mode="after")
    def _check(self):
        year = dt.date.today().year
        if not EARLIEST_BIRTH_YEAR <= self.birth_year <= year:
            raise ValueError(f"birth_year: {self.birth_year} must be between {EARLIEST_BIRTH_YEAR} and {year}")
        r = robots.by_name(self.robot)
        joints = list(r.joint_names)
        for field_name, table in (("ashworth", self.ashworth), ("range_of_motion", self.range_of_motion)):
            for j in table:
                if j not in joints:
                    raise ValueError(f"{field_name}: {j!r} is not a joint of {self.robot}: {joints}")
        for j, grade in self.ashworth.items():
            if grade not in subjects.ASHWORTH:
                raise ValueError(f"ashworth.{j}: {grade!r} must be one of {sorted(subjects.ASHWORTH)}")
        lower, upper = dict(zip(joints, r.lower, strict=True)), dict(zip(joints, r.upper, strict=True))
        for j, (lo, hi) in self.range_of_motion.items():
            if not lo < hi:
                raise ValueError(f"range_of_motion.{j}: [{lo}, {hi}] rad: the lower end must be below the upper")
            if lo < lower[j] - 1e-9 or hi > upper[j] + 1e-9:
                raise ValueError(
                    f"range_of_motion.{j}: [{lo:.3f}, {hi:.3f}] rad is outside the robot's range "
                    f"[{lower[j]:.3f}, {upper[j]:.3f}] rad"
                )
        self.subject()  # sex, stature, mass and side as the simulator checks them
        return self

    def subject(self) -> subjects.Subject:
        """The virtual subject of a simulated session: this person's stature,
        mass and side, and a spastic muscle group per joint graded above 0."""
        spastic = [subjects.Spasticity.ashworth(g, j) for j, g in sorted(self.ashworth.items()) if g != "0"]
        return subjects.Subject(
            sex=self.sex,
            height_m=self.height_m,
            mass_kg=self.mass_kg,
            side=self.side,
            name=self.pseudonym,
            spasticity=spastic or None,
        )


def visible(user: User) -> Select:
    """The patients ``user`` may see: every one for an administrator; for
    anyone else, their own and those shared with or assigned to them. A
    disabled account sees none."""
    query = select(Patient)
    if user.disabled:
        return query.where(false())
    if user.role == Role.admin:
        return query
    shared = select(PatientAccess.patient_id).where(PatientAccess.user_id == user.id)
    return query.where(or_(Patient.owner_id == user.id, Patient.id.in_(shared)))
