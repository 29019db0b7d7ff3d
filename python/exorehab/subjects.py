"""Virtual subjects and the subjects of the source documents.

A subject belongs to the truth plant only: the controller never sees these
numbers. Segment masses, COM positions and radii of gyration follow de Leva
(1996) and segment lengths Drillis & Contini (``../shared/reference/human-arm.md``);
the compiled core attaches the segments to each robot (documented in
``crates/core/src/world/human.rs`` and docs/simulation.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from exorehab.schema import check_number

__all__ = ["Subject", "Spasticity", "Tremor", "Voluntary", "ASHWORTH", "wu2019", "brahmi2019", "chen2020", "stiffest"]

DEG = math.pi / 180.0

# Modified Ashworth Scale presets for elbow-flexor spasticity (ASSUMED, within
# human-arm.md's indications): reflex gain (N·m·s/rad), velocity threshold
# (deg/s), and the factor on passive stiffness ("tone rises several-fold").
ASHWORTH = {
    "0": (0.0, math.inf, 1.0),
    "1": (0.1, 60.0, 1.5),
    "1+": (0.2, 45.0, 2.0),
    "2": (0.4, 30.0, 3.0),
    "3": (0.8, 20.0, 4.0),
    "4": (1.6, 10.0, 6.0),
}

LENGTH_FRACTIONS = (0.186, 0.146, 0.108)  # upper arm, forearm, hand / stature (Drillis & Contini)

# Bounds of the subject's numbers, checked when the object is made (issue 15,
# item 14: a negative gain or stiffness, NaN, or a damping of 1e9 failed in
# the middle of a trial, or not at all). Each is physiology's range with a
# wide margin; the viscous ones also keep the plant integrable: passive
# damping + voluntary damping + reflex gain act together on a joint, and
# their sum of 5 + 5 + 10 = 20 N·m·s/rad runs on every built-in robot, while
# 50 diverges within 10 ms on NUAA-7's forearm and PAM-4 (plants at 2 and 1 kHz).
#: Reflex gain (N·m·s/rad): ≥ 0 (a reflex resists the stretch; a negative one
#: would push along it, an energy source); ≤ 10, six times Ashworth 4's 1.6.
SPASTIC_GAIN_MAX = 10.0
#: Reflex velocity threshold (rad/s): ≥ 0; 1e9 stands for "never" (Ashworth 0).
SPASTIC_THRESHOLD_MAX = 1e9
#: Passive joint stiffness (N·m/rad) as given: ≤ 50, fifty times the healthy
#: default of 1 (an Ashworth grade multiplies it by up to 6 on top).
PASSIVE_STIFFNESS_MAX = 50.0
#: Passive joint damping (N·m·s/rad): ≤ 5, fifty times the healthy default 0.1.
PASSIVE_DAMPING_MAX = 5.0
#: Voluntary push: stiffness ≤ 500 N·m/rad (the elbow's stiffness under full
#: co-contraction is tens to a few hundred), damping ≤ 5 N·m·s/rad (five times
#: the default), start ≥ 0 s, move time in (0, 3600] s (a minimum-jerk move
#: divides by it).
VOLUNTARY_STIFFNESS_MAX = 500.0
VOLUNTARY_DAMPING_MAX = 5.0
MOVE_TIME_MAX_S = 3600.0


def _joint_name(field: str, v) -> str:
    if not isinstance(v, str) or not v:
        raise ValueError(f"{field}: {v!r} must be a joint name (a non-empty string)")
    return v


@dataclass(frozen=True)
class Spasticity:
    """τ = −gain·max(0, |q̇| − threshold)·sign(q̇) when q̇ stretches the muscle group.

    ``stretch_direction`` = −1: the group is stretched by negative velocity
    (elbow flexors stretched by extension, flexion being positive on every
    built-in robot).
    """

    joint: str = "elbow_fe"
    gain: float = 0.4
    threshold: float = 30.0 * DEG
    stretch_direction: float = -1.0

    def __post_init__(self):
        _joint_name("spasticity: joint", self.joint)
        check_number("spasticity: gain", self.gain, 0.0, SPASTIC_GAIN_MAX, unit="N·m·s/rad")
        check_number("spasticity: threshold", self.threshold, 0.0, SPASTIC_THRESHOLD_MAX, unit="rad/s")
        # Which way of moving stretches the muscle group: a sign, not a scale (0 would silently disable it).
        if isinstance(self.stretch_direction, bool) or self.stretch_direction not in (-1, 1):
            raise ValueError(f"spasticity: stretch_direction {self.stretch_direction!r} must be -1 or +1")

    @staticmethod
    def ashworth(grade: str, joint: str = "elbow_fe") -> Spasticity:
        if not isinstance(grade, str) or grade not in ASHWORTH:
            raise ValueError(f"spasticity: Modified Ashworth grade {grade!r} must be one of {sorted(ASHWORTH)}")
        gain, threshold, _ = ASHWORTH[grade]
        return Spasticity(joint, gain, threshold * DEG if math.isfinite(threshold) else 1e9)


@dataclass(frozen=True)
class Tremor:
    """A sinusoidal torque of ``frequency`` Hz (4–12) and ``amplitude`` N·m on ``joints``."""

    frequency: float = 6.0
    amplitude: float = 0.3
    joints: tuple[str, ...] = ("elbow_fe",)

    def __post_init__(self):
        check_number("tremor: frequency", self.frequency, 0.5, 30.0, unit="Hz")
        check_number("tremor: amplitude", self.amplitude, 0.0, 10.0, unit="N·m")
        if isinstance(self.joints, str) or not isinstance(self.joints, (tuple, list)) or not self.joints:
            raise ValueError(f"tremor: joints {self.joints!r} must be a non-empty tuple of joint names")
        for j in self.joints:
            _joint_name("tremor: joints", j)


@dataclass(frozen=True)
class Voluntary:
    """The subject pushes towards ``target`` (joint angles, rad) along a
    minimum-jerk path starting at ``start`` s and lasting ``move_time`` s:
    τ = K(q_int − q) + D(q̇_int − q̇). The intended path is known to tests,
    never to the controller."""

    target: tuple[float, ...]
    start: float = 0.5
    move_time: float = 2.0
    stiffness: float = 10.0
    damping: float = 1.0

    def __post_init__(self):
        t = self.target
        if isinstance(t, (str, bytes)) or not hasattr(t, "__len__") or len(t) == 0:
            raise ValueError(f"voluntary: target {t!r} must be joint angles (rad), one per joint")
        for k, x in enumerate(t):
            check_number(f"voluntary: target[{k}]", x, unit="rad")
        check_number("voluntary: start", self.start, 0.0, unit="s")
        check_number("voluntary: move_time", self.move_time, 0.0, MOVE_TIME_MAX_S, low_open=True, unit="s")
        check_number("voluntary: stiffness", self.stiffness, 0.0, VOLUNTARY_STIFFNESS_MAX, unit="N·m/rad")
        check_number("voluntary: damping", self.damping, 0.0, VOLUNTARY_DAMPING_MAX, unit="N·m·s/rad")


@dataclass
class Subject:
    """A virtual person wearing the robot.

    ``sex`` is "F" or "M"; segment lengths come from stature unless
    ``upper_arm_m``, ``forearm_m`` or ``hand_m`` are given. Passive joint
    stiffness (N·m/rad) and damping (N·m·s/rad) act on every joint about the
    robot's zero posture; healthy defaults are the middle of human-arm.md's
    ranges. ``spasticity`` is a Modified Ashworth grade ("0", "1", "1+", "2",
    "3", "4"), a :class:`Spasticity` or a list of them. ``side`` is recorded
    (segments are axisymmetric, so it does not change the rigid-body model).
    """

    sex: str
    height_m: float
    mass_kg: float
    side: str = "right"
    name: str = ""
    upper_arm_m: float | None = None
    forearm_m: float | None = None
    hand_m: float | None = None
    stiffness: float = 1.0
    damping: float = 0.1
    spasticity: str | Spasticity | list[Spasticity] | None = None
    tremor: Tremor | None = None
    voluntary: Voluntary | None = None
    _spastic: list[Spasticity] = field(init=False, repr=False, default_factory=list)

    def __post_init__(self):
        sex = self.sex.upper()[:1] if isinstance(self.sex, str) else ""
        if sex not in ("F", "M"):
            raise ValueError(f"sex: {self.sex!r} must be 'F' or 'M'")
        self.sex = sex
        if not isinstance(self.side, str) or self.side not in ("right", "left"):
            raise ValueError(f"side: {self.side!r} must be 'right' or 'left'")
        if not isinstance(self.name, str):
            raise ValueError(f"name: {self.name!r} must be a string")
        # A human stature and body mass; segment lengths a human's.
        check_number("height_m", self.height_m, 1.0, 2.5, unit="m (a human stature)")
        check_number("mass_kg", self.mass_kg, 20.0, 250.0, unit="kg (a human body mass)")
        check_number("stiffness", self.stiffness, 0.0, PASSIVE_STIFFNESS_MAX, unit="N·m/rad")
        check_number("damping", self.damping, 0.0, PASSIVE_DAMPING_MAX, unit="N·m·s/rad")
        for name in ("upper_arm_m", "forearm_m", "hand_m"):
            v = getattr(self, name)
            if v is not None:
                check_number(name, v, 0.03, 0.6, unit="m (a plausible segment length)")
        sp = self.spasticity
        if sp is None:
            self._spastic = []
        elif isinstance(sp, str):
            self._spastic = [Spasticity.ashworth(sp)]
            self.stiffness *= ASHWORTH[sp][2]
        elif isinstance(sp, Spasticity):
            self._spastic = [sp]
        elif isinstance(sp, (list, tuple)) and all(isinstance(x, Spasticity) for x in sp):
            self._spastic = list(sp)
        else:
            raise ValueError(
                f"spasticity: {sp!r} must be a Modified Ashworth grade ({', '.join(ASHWORTH)}), "
                "a Spasticity or a list of them"
            )
        if self.tremor is not None and not isinstance(self.tremor, Tremor):
            raise ValueError(f"tremor: {self.tremor!r} must be a Tremor or None")
        if self.voluntary is not None and not isinstance(self.voluntary, Voluntary):
            raise ValueError(f"voluntary: {self.voluntary!r} must be a Voluntary or None")
        if not self.name:
            self.name = f"{self.sex}-{self.height_m:.2f}m-{self.mass_kg:.0f}kg"

    @property
    def lengths(self) -> tuple[float, float, float]:
        """Upper arm, forearm, hand lengths (m)."""
        given = (self.upper_arm_m, self.forearm_m, self.hand_m)
        a, b, c = (g if g is not None else f * self.height_m for g, f in zip(given, LENGTH_FRACTIONS, strict=True))
        return (a, b, c)

    def spec(self) -> dict:
        """Plain data for the compiled core."""
        return {
            "name": self.name,
            "sex": self.sex,
            "height_m": float(self.height_m),
            "mass_kg": float(self.mass_kg),
            "side": self.side,
            "lengths": [float(x) for x in self.lengths],
            "stiffness": float(self.stiffness),
            "damping": float(self.damping),
            "spasticity": [
                {"joint": s.joint, "gain": s.gain, "threshold": s.threshold, "stretch_direction": s.stretch_direction}
                for s in self._spastic
            ],
            "tremor": None
            if self.tremor is None
            else {
                "joints": list(self.tremor.joints),
                "frequency": self.tremor.frequency,
                "amplitude": self.tremor.amplitude,
            },
            "voluntary": None
            if self.voluntary is None
            else {
                "target": [float(x) for x in self.voluntary.target],
                "start": self.voluntary.start,
                "move_time": self.voluntary.move_time,
                "stiffness": self.voluntary.stiffness,
                "damping": self.voluntary.damping,
            },
        }


# --- the documents' subjects (protocols.md → Subjects) ---------------------

_WU2019 = {"S1": ("M", 1.72, 63.0), "S2": ("M", 1.82, 72.0), "S3": ("F", 1.61, 50.0)}

# Document 002 gives no sex; ASSUMED male. Chapter 5's Table 5.5 and chapter
# 6's Table 6.4 report three subjects but only two are described: their
# subject 3 is ASSUMED to be chapter 3's subject 3 (1.68 m, 70 kg), chapter
# 6's subject 2 to be chapter 5's subject 2.
_BRAHMI2019 = {
    ("2", "A"): (1.73, 78.5),
    # Ch. 2's second subject is given only as a range ("27–30 years; 170–177
    # cm; 75–79 kg" for the two): ASSUMED 1.77 m, 75 kg, the range's other end.
    ("2", "B"): (1.77, 75.0),
    ("3", "1"): (1.78, 81.0),
    ("3", "2"): (1.83, 83.5),
    ("3", "3"): (1.68, 70.0),
    ("4", "1"): (1.77, 75.0),
    ("4", "2"): (1.73, 72.0),
    ("5", "1"): (1.77, 83.0),
    ("5", "2"): (1.83, 83.5),
    ("5", "3"): (1.68, 70.0),
    ("6", "1"): (1.77, 83.0),
    ("6", "2"): (1.83, 83.5),
    ("6", "3"): (1.68, 70.0),
}


def wu2019(subject_id: str) -> Subject:
    """Document 000's subjects S1, S2, S3."""
    if subject_id not in _WU2019:
        raise ValueError(f"wu2019: subject {subject_id!r} must be one of {sorted(_WU2019)}")
    sex, h, m = _WU2019[subject_id]
    return Subject(sex, h, m, name=f"wu2019-{subject_id}")


def brahmi2019(chapter: int | str, subject_id: str | int) -> Subject:
    """Document 002's subjects by chapter (2–6) and id."""
    key = (str(chapter), str(subject_id))
    if key not in _BRAHMI2019:
        raise ValueError(f"brahmi2019: no subject {subject_id!r} in chapter {chapter!r}; known: {sorted(_BRAHMI2019)}")
    h, m = _BRAHMI2019[key]
    return Subject("M", h, m, name=f"brahmi2019-ch{key[0]}-{key[1]}")


def chen2020() -> Subject:
    """Document 001's single healthy subject; no data are given: ASSUMED 1.75 m, 70 kg, male."""
    return Subject("M", 1.75, 70.0, name="chen2020")


def stiffest(robot) -> Subject:
    """The stiffest wearer a scenario admits on ``robot``: passive stiffness and damping, a reflex on
    every joint and a voluntary effort holding the home posture, each at its bound (1.75 m, 70 kg)."""
    from exorehab.robots import home

    return Subject(
        "M",
        1.75,
        70,
        stiffness=PASSIVE_STIFFNESS_MAX,
        damping=PASSIVE_DAMPING_MAX,
        spasticity=[Spasticity(joint=j, gain=SPASTIC_GAIN_MAX, threshold=0.0) for j in robot.joint_names],
        voluntary=Voluntary(
            tuple(home(robot)), stiffness=VOLUNTARY_STIFFNESS_MAX, damping=VOLUNTARY_DAMPING_MAX, move_time=0.5
        ),
    )
