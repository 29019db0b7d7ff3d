"""Performance metrics of the source documents: tracking, effort, step response.

Pure NumPy. Conventions shared by every function:

- Arrays are ``(N,)`` (one joint / axis) or ``(N, n)`` (n joints / axes) with
  time along axis 0.
- Angles are radians on input and output, except functions whose name ends in
  ``_deg`` (they return degrees) or ``_pct`` (percent).
- Errors are ``desired − actual`` (document 000, eq. 3); every metric here is
  even in the error, so the sign convention does not change a value.
- *Per-joint* functions return an array of shape ``(n,)`` for ``(N, n)``
  input and a ``float`` for ``(N,)`` input.
- Bad input (wrong shape, shapes that disagree, too few samples, nan/inf,
  non-real values, a time vector that does not increase) raises
  ``ValueError`` whose message starts with the argument's name.

Sources: document 000 (Wu et al. 2019, NABSMC) eqs. (29)–(31) and Table 3;
document 002 (Brahmi 2019, ETS-MARSE thesis) ch. 5–6 norms and Table 2.3;
the step metrics of 000 are defined in ``errata.md`` ("Step metrics").
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

__all__ = [
    "mae_deg",
    "maxe_deg",
    "prmse_pct",
    "rmse",
    "rmse_deg",
    "rms_error_norm",
    "rms_torque_norm",
    "rms",
    "peak_torque",
    "saturated_share",
    "control_effort",
    "chattering_index",
    "hf_energy_share",
    "hf_rms",
    "step_metrics",
    "cartesian_rms",
    "orientation_rms_deg",
    "tracking_summary",
]

_RAD2DEG = 180.0 / math.pi
#: Relative tolerance on the sample period for "uniform sampling".
UNIFORM_RTOL = 1e-6
#: Tolerance on ‖RᵀR − I‖_max for a rotation matrix.
ROTATION_TOL = 1e-6


# ---------------------------------------------------------------------------
# validation helpers


def _array(name: str, x, *, ndims: tuple[int, ...] = (1, 2), min_samples: int = 1) -> np.ndarray:
    """``x`` as a finite float array with an allowed number of dimensions."""
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot be read as a numeric array ({exc})") from None
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name}: expected real numbers, got dtype {a.dtype}")
    a = a.astype(float, copy=False)
    if a.ndim not in ndims:
        want = " or ".join({1: "(N,)", 2: "(N, n)", 3: "(N, 3, 3)"}.get(d, f"{d}-D") for d in ndims)
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if a.shape[0] < min_samples:
        raise ValueError(f"{name}: needs at least {min_samples} sample(s) along axis 0, got {a.shape[0]}")
    if a.ndim >= 2 and 0 in a.shape[1:]:
        raise ValueError(f"{name}: has an empty dimension, shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values (nan or inf)")
    return a


def _same_shape(ref_name: str, ref: np.ndarray, name: str, a: np.ndarray) -> None:
    if a.shape != ref.shape:
        raise ValueError(f"{name}: shape {a.shape} does not match {ref_name} shape {ref.shape}")


def _pair(name_des: str, x_des, name: str, x, *, min_samples: int = 1) -> tuple[np.ndarray, np.ndarray]:
    a = _array(name_des, x_des, min_samples=min_samples)
    b = _array(name, x, min_samples=min_samples)
    _same_shape(name_des, a, name, b)
    return a, b


def _time(name: str, t, n_samples: int, *, min_samples: int = 2) -> np.ndarray:
    """A strictly increasing 1-D time vector of length ``n_samples`` (seconds)."""
    a = _array(name, t, ndims=(1,), min_samples=min_samples)
    if a.shape[0] != n_samples:
        raise ValueError(f"{name}: has {a.shape[0]} samples, the signal has {n_samples}")
    if np.any(np.diff(a) <= 0.0):
        raise ValueError(f"{name}: must be strictly increasing")
    return a


def _scalar(name: str, x, *, positive: bool = False) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a real number, got {x!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    if positive and v <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {v}")
    return v


def _per_joint(value: np.ndarray, ndim: int):
    """A float for 1-D input, the ``(n,)`` array for 2-D input."""
    return float(value) if ndim == 1 else np.asarray(value, dtype=float)


def _row_sq_norm(x: np.ndarray) -> np.ndarray:
    """‖x(i)‖² per sample: x² for (N,), Σ_j x_ij² for (N, n)."""
    return x * x if x.ndim == 1 else np.sum(x * x, axis=1)


# ---------------------------------------------------------------------------
# joint tracking (document 000, eqs. 29-31)


def mae_deg(q_des, q):
    """Mean absolute error, degrees, per joint.

    ``MAE = (1/N) Σ_i |E_i|`` with ``E_i = θd_i − θ_i`` (document 000, eq. 29).
    Inputs in radians, ``(N,)`` or ``(N, n)``; returns degrees.
    """
    a, b = _pair("q_des", q_des, "q", q)
    return _per_joint(np.mean(np.abs(a - b), axis=0) * _RAD2DEG, a.ndim)


def maxe_deg(q_des, q):
    """Maximum absolute error, degrees, per joint.

    ``MAXE = max_i |E_i|`` with ``E_i = θd_i − θ_i`` (document 000, eq. 30).
    Inputs in radians; returns degrees.
    """
    a, b = _pair("q_des", q_des, "q", q)
    return _per_joint(np.max(np.abs(a - b), axis=0) * _RAD2DEG, a.ndim)


def prmse_pct(q_des, q):
    """Percentage root-mean-square error, percent, per joint.

    ``PRMSE = sqrt((1/N) Σ_i E_i²) / (max θd − min θd) × 100 %``
    (document 000, eq. 31; E_i = θd_i − θ_i). Dimensionless, so the angle
    unit cancels.

    A joint whose reference is constant (``max θd − min θd == 0``, a held
    joint) has no range to normalise by: its PRMSE is **nan** (no warning).
    """
    a, b = _pair("q_des", q_des, "q", q)
    err = np.sqrt(np.mean((a - b) ** 2, axis=0))
    span = np.max(a, axis=0) - np.min(a, axis=0)
    out = np.full(np.shape(span), np.nan)
    np.divide(err * 100.0, span, out=out, where=span > 0.0)
    return _per_joint(out, a.ndim)


def rmse(q_des, q):
    """Root-mean-square error per joint, in the inputs' unit (radians for angles).

    ``RMSE = sqrt((1/N) Σ_i (θd_i − θ_i)²)`` (the numerator of document 000,
    eq. 31; the joint RMS error of document 001, Table 3).
    """
    a, b = _pair("q_des", q_des, "q", q)
    return _per_joint(np.sqrt(np.mean((a - b) ** 2, axis=0)), a.ndim)


def rmse_deg(q_des, q):
    """Root-mean-square error per joint in degrees (inputs in radians).

    ``RMSE = sqrt((1/N) Σ_i (θd_i − θ_i)²) · 180/π`` (document 001, Table 3
    reports it in degrees).
    """
    a, b = _pair("q_des", q_des, "q", q)
    return _per_joint(np.sqrt(np.mean((a - b) ** 2, axis=0)) * _RAD2DEG, a.ndim)


# ---------------------------------------------------------------------------
# norms (document 002, ch. 5-6)


def rms_error_norm(e) -> float:
    """RMS of the error norm, ``‖e‖_RMS = sqrt((1/N) Σ_i ‖e(i)‖²)`` (document 002, Tables 5.5, 6.4).

    ``e`` is ``(N,)`` or ``(N, n)``; ``‖e(i)‖`` is the Euclidean norm over the
    n joints / axes of sample i. Same unit as ``e`` (rad, or m for a
    Cartesian error). Returns a float.
    """
    a = _array("e", e)
    return float(np.sqrt(np.mean(_row_sq_norm(a))))


def rms_torque_norm(tau) -> float:
    """RMS of the torque norm, ``‖τ‖_RMS = sqrt((1/N) Σ_i ‖τ(i)‖²)`` (document 002, Tables 5.5, 6.4).

    ``tau`` is ``(N,)`` or ``(N, n)`` in N·m; the norm is over joints at each
    sample. Returns a float in N·m.
    """
    a = _array("tau", tau)
    return float(np.sqrt(np.mean(_row_sq_norm(a))))


def rms(x):
    """RMS per column, ``sqrt((1/N) Σ_i x_i²)``, in the unit of ``x``. Per joint."""
    a = _array("x", x)
    return _per_joint(np.sqrt(np.mean(a * a, axis=0)), a.ndim)


# ---------------------------------------------------------------------------
# torque / effort


def peak_torque(tau):
    """Peak absolute torque per joint, ``max_i |τ_i|``, N·m."""
    a = _array("tau", tau)
    return _per_joint(np.max(np.abs(a), axis=0), a.ndim)


def saturated_share(tau, limit, level: float = 0.99) -> float:
    """The share of samples on which some joint's torque sits at ``level`` (99 %)
    or more of its limit: ``tau`` (N, n) N·m, ``limit`` (n,) N·m, each > 0."""
    a = _array("tau", tau, ndims=(2,))
    lim = np.asarray(limit, dtype=float)
    if lim.shape != (a.shape[1],) or not np.all(np.isfinite(lim) & (lim > 0)):
        raise ValueError(f"limit: expected {a.shape[1]} finite limits > 0, got {lim.tolist()}")
    return float(np.mean(np.any(np.abs(a) >= level * lim, axis=1)))


def control_effort(t, tau) -> float:
    """Control effort ``∫ ‖τ(t)‖² dt`` by the trapezoid rule, N²·m²·s.

    ``‖τ‖`` is the Euclidean norm over joints (``τ²`` for ``(N,)`` input);
    ``t`` (s) is strictly increasing, not necessarily uniform; at least 2
    samples. Returns a float.
    """
    a = _array("tau", tau, min_samples=2)
    tt = _time("t", t, a.shape[0])
    p = _row_sq_norm(a)
    return float(np.sum(np.diff(tt) * (p[1:] + p[:-1]) * 0.5))


def chattering_index(tau):
    """Chattering index per joint, ``(1/(N−1)) Σ_k |τ_{k+1} − τ_k|``, N·m per sample.

    The mean absolute sample-to-sample torque change (at least 2 samples). It
    depends on the sampling rate: compare controllers at the same rate.
    """
    a = _array("tau", tau, min_samples=2)
    return _per_joint(np.mean(np.abs(np.diff(a, axis=0)), axis=0), a.ndim)


def _hf_energy(t, tau, cutoff_hz):
    """(energy above the cutoff, total energy, constant-column mask, N, ndim)
    of the one-sided spectrum (see :func:`hf_energy_share`)."""
    a = _array("tau", tau, min_samples=2)
    tt = _time("t", t, a.shape[0])
    fc = _scalar("cutoff_hz", cutoff_hz, positive=True)
    steps = np.diff(tt)
    dt = (tt[-1] - tt[0]) / (tt.shape[0] - 1)
    if np.max(np.abs(steps - dt)) > UNIFORM_RTOL * dt:
        raise ValueError(f"t: must be uniformly sampled (steps vary by more than {UNIFORM_RTOL:g} relative)")
    x2 = a.reshape(a.shape[0], -1)
    xd = x2 - np.mean(x2, axis=0)
    n = x2.shape[0]
    spec = np.abs(np.fft.rfft(xd, axis=0)) ** 2
    freqs = np.fft.rfftfreq(n, d=dt)
    w = np.full(freqs.shape, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    energy = w[:, None] * spec
    total = np.sum(energy, axis=0)
    high = np.sum(energy[freqs > fc], axis=0)
    # A constant column leaves only rounding residue after removing the mean.
    scale = np.max(np.abs(x2), axis=0)
    flat = np.max(np.abs(xd), axis=0) <= 64.0 * np.finfo(float).eps * scale
    return high, total, flat, n, a.ndim


def hf_energy_share(t, tau, cutoff_hz):
    """Share of a signal's energy above ``cutoff_hz``, per joint, in [0, 1].

    The mean of each column is removed, then (Parseval, one-sided spectrum)
    ``share = Σ_{f_k > f_c} w_k |X_k|² / Σ_k w_k |X_k|²`` with ``X = rfft(x)``,
    ``f_k = k / (N Δt)`` and ``w_k = 2`` except ``w = 1`` at ``f = 0`` and at the
    Nyquist bin (even N). Bins strictly above the cutoff count as high
    frequency. No window is applied: a tone that is not a whole number of
    periods in the record leaks into neighbouring bins.

    ``t`` (s) must be uniformly sampled: every step within ``UNIFORM_RTOL``
    (relative) of the mean step. ``cutoff_hz`` > 0. A column that is constant
    (no energy after removing the mean) gives **nan**.
    """
    high, total, flat, _, ndim = _hf_energy(t, tau, cutoff_hz)
    share = np.full(total.shape, np.nan)
    np.divide(high, total, out=share, where=~flat)
    return _per_joint(share[0] if ndim == 1 else share, ndim)


#: Chattering in the documents' sense — the control input oscillating far
#: faster than the motion it tracks — as the torque's RMS above this
#: frequency (Hz): 5× the fastest reference of the documents' tasks (1 Hz,
#: document 000 Table 2's last segment) and above voluntary arm motion
#: (ASSUMED; the documents show chattering in figures only).
CHATTER_CUTOFF_HZ = 5.0


def hf_rms(t, tau, cutoff_hz=CHATTER_CUTOFF_HZ):
    """RMS of a signal's content above ``cutoff_hz``, per joint (the signal's
    unit, N·m for a torque): ``sqrt(Σ_{f_k > f_c} w_k |X_k|²) / N``, the same
    one-sided spectrum as :func:`hf_energy_share` (Parseval: the RMS of the
    signal high-passed by an ideal filter). A constant column gives 0."""
    high, _, flat, n, ndim = _hf_energy(t, tau, cutoff_hz)
    r = np.where(flat, 0.0, np.sqrt(high) / n)
    return _per_joint(r[0] if ndim == 1 else r, ndim)


# ---------------------------------------------------------------------------
# step response (document 000, Table 3; definitions in errata.md)


def _first_crossing(t: np.ndarray, z: np.ndarray, level: float) -> float:
    """Time z first reaches ``level`` (linear interpolation), nan if never."""
    hit = np.flatnonzero(z >= level)
    if hit.size == 0:
        return math.nan
    k = int(hit[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (level - z[k - 1]) / (z[k] - z[k - 1]) * (t[k] - t[k - 1]))


def _entry_for_good(t: np.ndarray, dev: np.ndarray, band: float) -> float:
    """Time after which ``dev <= band`` until the end of ``t`` (interpolated); nan if the last sample is outside."""
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return float(t[0])
    k = int(outside[-1])
    if k == dev.shape[0] - 1:
        return math.nan
    return float(t[k] + (dev[k] - band) / (dev[k] - dev[k + 1]) * (t[k + 1] - t[k]))


def _step_column(t, z, step_time, impulse_time, band) -> tuple[float, float, float, float, float]:
    win = (t >= step_time) if impulse_time is None else (t >= step_time) & (t < impulse_time)
    tw, zw = t[win], z[win]
    t10 = _first_crossing(tw, zw, 0.1)
    t90 = _first_crossing(tw, zw, 0.9)
    rise = t90 - t10 if math.isfinite(t90) else math.nan
    settling = _entry_for_good(tw, np.abs(zw - 1.0), band) - step_time
    overshoot = max(0.0, float(np.max(zw)) - 1.0) * 100.0
    if impulse_time is None:
        return rise, settling, overshoot, math.nan, math.nan
    after = t >= impulse_time
    ta, dev = t[after], np.abs(z[after] - 1.0)
    deviation = float(np.max(dev)) * 100.0
    recovery = _entry_for_good(ta, dev, band) - impulse_time
    return rise, settling, overshoot, deviation, recovery


def step_metrics(t, y, step_time, initial, final, impulse_time=None, band=0.02) -> dict:
    """Step-response metrics RT, ST, OSR, OSD, DTP (document 000, Table 3; errata.md "Step metrics").

    The commanded step goes from ``initial`` to ``final`` at ``step_time``;
    ``step = final − initial`` (≠ 0, either sign). The output is normalised,
    ``z = (y − initial) / step``, so that every definition below is the same
    for positive and negative steps (z goes 0 → 1). The *step window* is
    ``step_time ≤ t < impulse_time`` (to the end of the record without an
    impulse); the *recovery window* is ``t ≥ impulse_time``. Crossing times are
    interpolated linearly between samples.

    Returned keys (seconds, or percent of ``|step|``):

    - ``rise_time`` RT = t(z first reaches 0.9) − t(z first reaches 0.1),
      in the step window; **nan** if z never reaches 0.9.
    - ``settling_time`` ST = time from ``step_time`` until ``|y − final| ≤
      band·|step|`` holds for every later sample of the step window; **nan** if
      the last sample of the window is outside the band (never settles).
    - ``overshoot_pct`` OSR = ``max(0, max z − 1) × 100`` over the step window:
      the peak excursion beyond ``final`` in the direction of the step; 0 if
      the output never passes ``final``.
    - ``impulse_deviation_pct`` OSD = ``max |z − 1| × 100`` over the recovery
      window: peak deviation from ``final`` after the impulse, either
      direction; **nan** without ``impulse_time``.
    - ``disturbance_recovery_time`` DTP = time from ``impulse_time`` until
      ``|y − final| ≤ band·|step|`` for every later sample; 0 if the output
      never leaves the band; **nan** if the record ends outside the band, or
      without ``impulse_time``.

    "For good" can only mean "until the end of the window": a record that
    ends right after the output enters the band cannot tell more.

    ``t`` (s): strictly increasing ``(N,)``, N ≥ 2. ``y``: ``(N,)`` — the
    values are floats — or ``(N, n)`` — each value is an ``(n,)`` array, and
    ``initial``, ``final`` may be scalars or ``(n,)``. ``step_time`` must lie in
    ``[t[0], t[-1])`` with at least 2 samples in the step window;
    ``impulse_time`` (optional) after ``step_time`` and ``≤ t[-1]``.
    ``band`` in (0, 1), default 0.02 (±2 %).
    """
    ya = _array("y", y, min_samples=2)
    tt = _time("t", t, ya.shape[0])
    ts = _scalar("step_time", step_time)
    if not tt[0] <= ts < tt[-1]:
        raise ValueError(f"step_time: {ts} is outside the record [{tt[0]}, {tt[-1]})")
    ti = None
    if impulse_time is not None:
        ti = _scalar("impulse_time", impulse_time)
        if not ts < ti <= tt[-1]:
            raise ValueError(f"impulse_time: {ti} must be after step_time {ts} and not after t[-1] = {tt[-1]}")
    if np.count_nonzero((tt >= ts) & (tt < (ti if ti is not None else math.inf))) < 2:
        raise ValueError("step_time: fewer than 2 samples between the step and the impulse / end of record")
    b = _scalar("band", band, positive=True)
    if b >= 1.0:
        raise ValueError(f"band: must be in (0, 1), got {b}")
    y2 = ya.reshape(ya.shape[0], -1)
    n = y2.shape[1]
    y0 = _array("initial", np.broadcast_to(initial, (n,)) if np.ndim(initial) == 0 else initial, ndims=(1,))
    y1 = _array("final", np.broadcast_to(final, (n,)) if np.ndim(final) == 0 else final, ndims=(1,))
    for name, v in (("initial", y0), ("final", y1)):
        if v.shape != (n,):
            raise ValueError(f"{name}: expected a scalar or shape ({n},), got {v.shape}")
    step = y1 - y0
    if np.any(step == 0.0):
        raise ValueError("final: equals initial (a step of size 0)")
    z = (y2 - y0) / step
    cols = [_step_column(tt, z[:, j], ts, ti, b) for j in range(n)]
    keys = ("rise_time", "settling_time", "overshoot_pct", "impulse_deviation_pct", "disturbance_recovery_time")
    if ya.ndim == 1:
        return {k: float(v) for k, v in zip(keys, cols[0], strict=True)}
    return {k: np.array([c[i] for c in cols]) for i, k in enumerate(keys)}


# ---------------------------------------------------------------------------
# Cartesian (document 002, Table 2.3)


def cartesian_rms(x_des, x) -> np.ndarray:
    """RMS position error per axis, ``sqrt((1/N) Σ_i (x_des,i − x_i)²)``, shape (3,), unit of the input (m).

    ``x_des``, ``x``: ``(N, 3)`` (document 002, Table 2.3: e_x, e_y, e_z).
    """
    a, b = _pair("x_des", x_des, "x", x)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"x_des: expected shape (N, 3), got {a.shape}")
    return np.sqrt(np.mean((a - b) ** 2, axis=0))


def _rotations(name: str, r) -> np.ndarray:
    a = _array(name, r, ndims=(3,))
    if a.shape[1:] != (3, 3):
        raise ValueError(f"{name}: expected shape (N, 3, 3), got {a.shape}")
    gram = np.einsum("nki,nkj->nij", a, a)
    if np.max(np.abs(gram - np.eye(3))) > ROTATION_TOL or np.any(np.linalg.det(a) <= 0.0):
        raise ValueError(f"{name}: not rotation matrices (orthonormal with det +1, tolerance {ROTATION_TOL:g})")
    return a


def orientation_rms_deg(R_des, R) -> np.ndarray:
    """RMS orientation error as roll, pitch, yaw, degrees, shape (3,).

    At each sample the error rotation ``E = R_desᵀ R`` (the actual frame seen
    from the desired one) is written in URDF roll-pitch-yaw,
    ``E = Rz(yaw) Ry(pitch) Rx(roll)``:
    ``roll = atan2(E21, E22)``, ``pitch = atan2(−E20, sqrt(E00² + E10²))``,
    ``yaw = atan2(E10, E00)`` (each in (−180°, 180°], pitch in [−90°, 90°]);
    then ``sqrt((1/N) Σ_i angle_i²)`` per angle (document 002, Table 2.3:
    α, β, γ). ``R_des``, ``R``: ``(N, 3, 3)`` rotation matrices (checked to
    ``ROTATION_TOL``). Near pitch = ±90° the roll/yaw split is ill-defined.
    """
    a = _rotations("R_des", R_des)
    b = _rotations("R", R)
    _same_shape("R_des", a, "R", b)
    e = np.einsum("nki,nkj->nij", a, b)
    roll = np.arctan2(e[:, 2, 1], e[:, 2, 2])
    pitch = np.arctan2(-e[:, 2, 0], np.hypot(e[:, 0, 0], e[:, 1, 0]))
    yaw = np.arctan2(e[:, 1, 0], e[:, 0, 0])
    ang = np.stack([roll, pitch, yaw], axis=1)
    return np.sqrt(np.mean(ang**2, axis=0)) * _RAD2DEG


# ---------------------------------------------------------------------------
# summary


def tracking_summary(q_des, q, tau, joint_names: Sequence[str] | None = None) -> dict:
    """Every joint-tracking metric of one trial, as returned by a simulated trial's ``.metrics()``.

    ``q_des``, ``q`` (rad) and ``tau`` (N·m) share one shape, ``(N, n)`` or
    ``(N,)`` (one joint), N ≥ 2. Per-joint values are always ``(n,)`` arrays
    (also for one joint); the two norms are floats:

    ``mae_deg``, ``maxe_deg``, ``prmse_pct`` (nan for a held joint), ``rmse``
    (rad), ``rms_error`` (‖e‖_RMS, rad), ``rms_torque`` (‖τ‖_RMS, N·m),
    ``peak_torque`` (N·m), ``chattering`` (N·m per sample), and
    ``joint_names`` (list of n strings; ``q0 … q{n-1}`` when not given).
    """
    a, b = _pair("q_des", q_des, "q", q, min_samples=2)
    c = _array("tau", tau, min_samples=2)
    _same_shape("q", b, "tau", c)
    if a.ndim == 1:
        a, b, c = a[:, None], b[:, None], c[:, None]
    n = a.shape[1]
    if joint_names is None:
        names = [f"q{j}" for j in range(n)]
    else:
        if isinstance(joint_names, str):
            raise ValueError("joint_names: expected a sequence of names, got a single string")
        names = [str(s) for s in joint_names]
        if len(names) != n:
            raise ValueError(f"joint_names: has {len(names)} names for {n} joints")
    return {
        "joint_names": names,
        "mae_deg": mae_deg(a, b),
        "maxe_deg": maxe_deg(a, b),
        "prmse_pct": prmse_pct(a, b),
        "rmse": rmse(a, b),
        "rms_error": rms_error_norm(a - b),
        "rms_torque": rms_torque_norm(c),
        "peak_torque": peak_torque(c),
        "chattering": chattering_index(c),
    }


# Trial metrics: the rows of csv and results.csv, computed here and
# only here (experiment files, suites, tuning).

TRACKING = ("mae_deg", "maxe_deg", "prmse_pct", "rmse_deg")
STEP = ("rise_time", "settling_time", "overshoot_pct", "impulse_deviation_pct", "disturbance_recovery_time")
#: Every metric a row of an experiment's metrics.csv may carry (``trial_metrics``,
#: and the runner's ``path_error_m`` / ``path_spread_m``): the names claims and
#: published values may use. An experiment file naming another is refused.
ROW_METRICS = frozenset(
    (
        *TRACKING,
        *STEP,
        "rms_error",
        "rms_torque",
        "chattering",
        "chattering_hf",
        "rms_cartesian_error_m",
        *(f"{p}_e{a}_cm" for p in ("rms", "ik") for a in "xyz"),
        *(f"{p}_e{a}_deg" for p in ("rms", "ik") for a in ("alpha", "beta", "gamma")),
        "rms_camera_error_m",
        "intention_error_m",
        "interaction_force_rms_n",
        "patient_work_j",
        "path_error_m",
        "path_spread_m",
    )
)


def trial_metrics(exp, spec, task, trial, robot=None) -> list[tuple[str, str, float]]:
    """(joint, metric, value) rows of one trial: ``exp`` gives ``measure``
    ("sensor": the tracking error on the measured angle, as the documents
    report; "true": on the true angle) and the per-joint ``metrics`` to
    compute; ``spec`` is the task's schema (an experiment-file task)."""
    y = trial.q_meas if exp.measure == "sensor" else trial.q
    rows = []
    idx = {n: i for i, n in enumerate(trial.joint_names)}
    for joint in spec.joints:
        i = idx[joint]
        if spec.kind == "Step":
            sm = step_metrics(
                trial.t,
                y[:, i],
                spec.time_s,
                task.initial_rad[i],
                task.target_rad[i],
                spec.impulse.time_s if spec.impulse else None,
            )
            rows += [(joint, k, float(sm[k])) for k in STEP if k in exp.metrics]
        else:
            for name in exp.metrics:
                if name in TRACKING:
                    rows.append((joint, name, float(globals()[name](trial.q_des[:, i], y[:, i]))))
    e = trial.q_des - y
    rows.append(("all", "rms_error", rms_error_norm(e)))
    rows.append(("all", "rms_torque", rms_torque_norm(trial.tau)))
    if spec.cartesian:
        # End-effector error: the true position, and what the camera saw when one is fitted.
        ex_true = trial.x_des[:, :3] - trial.x
        rows.append(("all", "rms_cartesian_error_m", rms_error_norm(ex_true)))
        for axis, col in zip("xyz", ex_true.T, strict=True):  # document 002 Table 2.3's e_x, e_y, e_z
            rows.append(("all", f"rms_e{axis}_cm", 100.0 * float(rms(col))))
        if spec.ik in ("hik", "pik") and robot is not None:
            # Pose tasks (the start orientation held): Table 2.3's α, β, γ as
            # roll/pitch/yaw of R_desᵀR of the true handle, and the IK's own
            # error, FK(q_d) against the desired pose (ik_*).
            r_des = robot.fk(trial.q_des[0])[:3, :3]
            for prefix, q in (("rms", trial.q), ("ik", trial.q_des)):
                pos, rot = pose_errors(robot, q, trial.x_des[:, :3], r_des)
                if prefix == "ik":
                    for axis, col in zip("xyz", pos.T, strict=True):
                        rows.append(("all", f"ik_e{axis}_cm", 100.0 * float(rms(col))))
                for name, col in zip(("alpha", "beta", "gamma"), rot.T, strict=True):
                    rows.append(("all", f"{prefix}_e{name}_deg", float(np.degrees(rms(col)))))
        if trial.camera is not None:
            # What the camera-based controllers track: the path relative to where the camera saw the start.
            seen = (trial.camera - trial.camera[0]) - (trial.x_des[:, :3] - trial.x_des[0, :3])
            rows.append(("all", "rms_camera_error_m", rms_error_norm(seen)))
    for joint in spec.joints:
        i = idx[joint]
        rows.append((joint, "chattering", float(chattering_index(trial.tau[:, i]))))
        rows.append((joint, "chattering_hf", float(hf_rms(trial.t, trial.tau[:, i]))))
    if trial.patient_force is not None:
        # Active tasks: how well the robot followed the patient's intention,
        # how much the patient felt, and the work the patient did.
        rows.append(("all", "intention_error_m", rms_error_norm(trial.intended - trial.x)))
        rows.append(("all", "interaction_force_rms_n", rms_error_norm(trial.patient_force)))
        v = np.gradient(trial.x, trial.t, axis=0)
        power = np.sum(trial.patient_force * v, axis=1)
        rows.append(("all", "patient_work_j", float(np.sum(np.abs(power)) * (trial.t[1] - trial.t[0]))))
    return rows


def pose_errors(robot, q, x_des, r_des, stride: int = 10):
    """Position (m) and roll/pitch/yaw (rad) errors of FK(q) against (x_des, r_des)
    at every ``stride``-th sample: two (N, 3) arrays."""
    t = np.stack([robot.fk(qk) for qk in q[::stride]])  # (N, 4, 4); the rest vectorised
    r = np.einsum("ji,njk->nik", r_des, t[:, :3, :3])  # r_desᵀ · R(q)
    pos = t[:, :3, 3] - x_des[::stride]
    rot = np.stack(
        [
            np.arctan2(r[:, 2, 1], r[:, 2, 2]),
            -np.arcsin(np.clip(r[:, 2, 0], -1, 1)),
            np.arctan2(r[:, 1, 0], r[:, 0, 0]),
        ],
        axis=1,
    )
    return pos, rot


def pam4_hand(q, l1: float, l2: float) -> np.ndarray:
    """Document 001's end-effector position (eqs. 2–4): R1 = R_wN Rz(θ1)Ry(θ2)Rx(θ3),
    elbow at R1·(l1, 0, 0), hand at elbow + R1 Ry(θ4)·(l2, 0, 0); (N, 3) for (N, 4) angles."""

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    r_wn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    out = []
    for t1, t2, t3, t4 in np.atleast_2d(q):
        r1 = r_wn @ rz(t1) @ ry(t2) @ rx(t3)
        out.append(r1 @ [l1, 0, 0] + r1 @ ry(t4) @ [l2, 0, 0])
    return np.array(out)


def path_spread(paths: list[np.ndarray]) -> float:
    """Mean over time of the largest distance between any two paths (m)."""
    p = np.stack(paths)  # (variants, N, 3)
    d = np.linalg.norm(p[:, None, :, :] - p[None, :, :, :], axis=-1)  # (v, v, N)
    return float(d.max(axis=(0, 1)).mean())


# Instability: a suite run is judged over the whole trial (``instability``),
# not on its last sample — a run can end near its reference by chance after
# swinging through its end stops, or sit pinned at its torque limits far off
# the path. Every bound is ASSUMED; each value is chosen against the default
# suite's runs (full length, four patients including the most spastic, and
# the quick suite): the working laws stay well inside it.

#: Any joint more than this (rad, ≈ 57°) off its reference at any time, on
#: top of the reference's own largest one-sample jump on that joint (a step's
#: size: the error a step imposes is not the controller's). The default
#: suite's laws peak at 0.85 rad (PID on NUAA-7's 90° sinusoid) but on the
#: pneumatic robot, where PID swings 1.2–1.8 rad off on spastic patients and
#: FSMC's held joint reaches 1.0 rad on one.
UNSTABLE_PEAK_JOINT_RAD = 1.0
#: On a Cartesian path, the handle more than this (m) from its reference at any
#: time: beyond the size of the paths themselves (offsets up to 0.19 m); the
#: worst other run of the default suite peaks at 0.21 m.
UNSTABLE_PEAK_HANDLE_M = 0.25
#: Any joint more than this (rad, ≈ 11°) outside its range: the end stops
#: were broken through (a 1e9 N push; a spinning joint). The default suite's
#: runs stay within 0.08 rad of their ranges (joints resting on a stop).
UNSTABLE_BEYOND_RANGE_RAD = 0.2
#: Saturated (some joint's command at its torque limit) for more than this
#: fraction of the trial, while far off (the two bounds below): the law is
#: pinned at its limits, not controlling. Saturation alone is no sign —
#: ETS-MARSE's TDE and BFO laws sit on a wrist joint's limit up to 98 % of the
#: time while tracking to 2 mrad.
UNSTABLE_SATURATED_FRACTION = 0.9
#: ‖e‖_RMS (rad, all joints) over the trial that counts as far off when
#: saturated: ten times the worst saturated working law's (ETS-MARSE's joint
#: tasks track to 0.01 rad).
UNSTABLE_SATURATED_JOINT_RAD = 0.1
#: The handle's RMS error (m) that counts as far off when saturated: the
#: camera-based laws' error on the camera scenario is 0.5–2 cm.
UNSTABLE_SATURATED_HANDLE_M = 0.05
#: The end of a trial: its last tenth, judged by its RMS error — not one sample.
UNSTABLE_TAIL_FRACTION = 0.1
#: Ends lost: over the tail, ‖e‖_RMS (the error norm over all joints) above
#: LOST_JOINT_RAD (rad, ≈ 30°), or on a Cartesian path the handle's RMS error above
#: LOST_HANDLE_M (m); on a Cartesian path the redundant arm's joints may
#: rightly drift in the null space (a visual law's wrist does), so there the
#: handle decides (and UNSTABLE_BEYOND_RANGE_RAD bounds the drift).
LOST_JOINT_RAD = 0.5
LOST_HANDLE_M = 0.10
#: Diverging: the tail's RMS error more than this many times the RMS error
#: before it, and above the floors below (an error growing from the sensors'
#: resolution is not a divergence). The default suite's runs stay under 3.3×.
UNSTABLE_GROWTH = 4.0
UNSTABLE_GROWTH_JOINT_RAD = 0.1
UNSTABLE_GROWTH_HANDLE_M = 0.02


def _rms_rows(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(_row_sq_norm(e)))) if len(e) else 0.0


def instability(spec, trial, robot=None) -> str:
    """Why a run is unstable, judged over the whole trial ("" if it is not):

    - a non-finite value in the state, torque, command or handle position;
    - a peak error above UNSTABLE_PEAK_JOINT_RAD on any joint (beyond the
      reference's own jumps), or on a Cartesian path the handle's above
      UNSTABLE_PEAK_HANDLE_M;
    - a joint more than UNSTABLE_BEYOND_RANGE_RAD outside its range;
    - saturated more than UNSTABLE_SATURATED_FRACTION of the trial while
      ‖e‖_RMS exceeds UNSTABLE_SATURATED_JOINT_RAD (the handle's RMS error
      UNSTABLE_SATURATED_HANDLE_M on a Cartesian path);
    - ending lost: the RMS error over the last UNSTABLE_TAIL_FRACTION above
      LOST_JOINT_RAD (LOST_HANDLE_M);
    - diverging: that tail error UNSTABLE_GROWTH times the error before it,
      and above UNSTABLE_GROWTH_JOINT_RAD (UNSTABLE_GROWTH_HANDLE_M).

    Joint errors are on the true angle, all joints. ``robot`` gives the
    torque limits and ranges (the two rules that need them are skipped
    without it)."""
    arrays = {"q": trial.q, "q_des": trial.q_des, "x": trial.x}
    for name in ("tau", "command"):
        if getattr(trial, name, None) is not None:
            arrays[name] = getattr(trial, name)
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            return f"non-finite {name}"
    e = np.asarray(trial.q_des, dtype=float) - np.asarray(trial.q, dtype=float)
    n = len(e)
    if spec.cartesian:
        x_des = np.asarray(trial.x_des, dtype=float)[:, :3]
        err = np.linalg.norm(x_des - trial.x, axis=1)
        jump = float(np.max(np.linalg.norm(np.diff(x_des, axis=0), axis=1))) if n > 1 else 0.0
        if err.max() > UNSTABLE_PEAK_HANDLE_M + jump:
            return f"the handle {err.max():.3g} m off its path (bound {UNSTABLE_PEAK_HANDLE_M} m)"
        unit, bounds = "m", (UNSTABLE_SATURATED_HANDLE_M, LOST_HANDLE_M, UNSTABLE_GROWTH_HANDLE_M)
    else:
        err = np.linalg.norm(e, axis=1)
        jumps = np.max(np.abs(np.diff(trial.q_des, axis=0)), axis=0) if n > 1 else np.zeros(e.shape[1])
        over = np.max(np.abs(e), axis=0) - jumps
        if over.max() > UNSTABLE_PEAK_JOINT_RAD:
            j = int(np.argmax(over))
            names = getattr(trial, "joint_names", None)
            name = names[j] if names else f"joint {j}"
            return f"{name} {np.max(np.abs(e[:, j])):.3g} rad off its reference (bound {UNSTABLE_PEAK_JOINT_RAD} rad)"
        unit, bounds = "rad", (UNSTABLE_SATURATED_JOINT_RAD, LOST_JOINT_RAD, UNSTABLE_GROWTH_JOINT_RAD)
    sat_bound, lost_bound, floor = bounds
    if robot is not None:
        q = np.asarray(trial.q, dtype=float)
        beyond = np.maximum(np.asarray(robot.lower) - q, q - np.asarray(robot.upper)).max()
        if beyond > UNSTABLE_BEYOND_RANGE_RAD:
            return f"a joint {beyond:.3g} rad outside its range (bound {UNSTABLE_BEYOND_RANGE_RAD} rad)"
        if getattr(trial, "command", None) is not None:
            lim = np.asarray(robot.effort_limit)
            saturated = float(np.mean(np.any(np.abs(trial.command) >= lim - 1e-9, axis=1)))
            rms_err = _rms_rows(err)
            if saturated > UNSTABLE_SATURATED_FRACTION and rms_err > sat_bound:
                return (
                    f"saturated {saturated:.0%} of the trial with an RMS error of {rms_err:.3g} {unit} "
                    f"(bounds {UNSTABLE_SATURATED_FRACTION:.0%}, {sat_bound} {unit})"
                )
    k = max(1, int(round(n * UNSTABLE_TAIL_FRACTION)))
    tail, before = _rms_rows(err[-k:]), _rms_rows(err[:-k])
    if tail > lost_bound:
        return f"ends {tail:.3g} {unit} off (RMS over its last tenth; bound {lost_bound} {unit})"
    if tail > floor and tail > UNSTABLE_GROWTH * before:
        return f"diverging: {tail:.3g} {unit} at the end against {before:.3g} {unit} before (×{UNSTABLE_GROWTH} bound)"
    return ""


def lost(spec, trial, robot=None) -> bool:
    """An unstable run (``instability`` gives the reason)."""
    return bool(instability(spec, trial, robot))


def run_metrics(robot, spec, task, trial) -> list[tuple[str, str, float]]:
    """A suite run's metric rows: the experiment files' rows (per-joint MAE and
    RMSE on the measured angle, norms, chattering, Cartesian errors) plus the
    time spent saturated and outside the joint limits."""
    exp = _Measured()
    rows = trial_metrics(exp, spec, task, trial, robot)
    lim = np.asarray(robot.effort_limit)
    saturated = np.any(np.abs(trial.command) >= lim - 1e-9, axis=1)
    rows.append(("all", "saturation_time_s", float(saturated.mean() * trial.t[-1])))
    outside = np.any((trial.q < np.asarray(robot.lower) - 1e-3) | (trial.q > np.asarray(robot.upper) + 1e-3), axis=1)
    rows.append(("all", "limit_violation_s", float(outside.mean() * trial.t[-1])))
    return rows


#: A suite run's joint tracking error is on the measured angle, as the documents report.
SUITE_MEASURE = "sensor"


class _Measured:
    """What a suite run measures: the experiment files' rows on the measured angle."""

    measure = SUITE_MEASURE
    metrics = ("mae_deg", "rmse_deg")


# What each metric row is computed on: the column ``measured_on`` of
# metrics.csv and results.csv. "sensor": what the controller's sensors saw
# (the measured joint angle, the camera); "true": the plant's true state or
# the torque actually applied; "command": the controller's raw output;
# "reference": the reference itself (the IK's own error); "none": a flag.
_ON_TRUE = {
    "rms_torque",
    "chattering",
    "chattering_hf",
    "limit_violation_s",
    "unstable",
    "rms_cartesian_error_m",
    "intention_error_m",
    "interaction_force_rms_n",
    "patient_work_j",
    "path_error_m",
    "path_spread_m",
}
# The handle's pose error per axis (document 002 Table 2.3), of the true
# handle (rms_…) and of the IK's own solution (ik_…).
_POSE = re.compile(r"rms_e[xyz]_cm|rms_e(alpha|beta|gamma)_deg")
_IK_POSE = re.compile(r"ik_e[xyz]_cm|ik_e(alpha|beta|gamma)_deg")
_ON = {"saturation_time_s": "command", "rms_camera_error_m": "sensor", "failed": "none"}


def measured_on(metric: str, measure: str) -> str:
    """What ``metric`` is computed on when the joint tracking error is taken
    on ``measure`` ("sensor": the measured angle; "true": the true angle)."""
    if measure not in ("sensor", "true"):
        raise ValueError(f"measure: {measure!r} must be 'sensor' or 'true'")
    if metric in _ON:
        return _ON[metric]
    if metric in _ON_TRUE or _POSE.fullmatch(metric):
        return "true"
    if _IK_POSE.fullmatch(metric):
        return "reference"
    return measure
