"""exorehab.metrics against analytic signals with hand-derived values.

Sampling and tolerances: unless said otherwise dt = 1e-4 s and the signals
cover whole periods with the extrema on sample instants, so

- discrete means of sin² / cos² over whole periods are exact (orthogonality of
  the sampled sinusoids): only rounding, rel 1e-12;
- the sampled max of a sinusoid is its amplitude: rel 1e-9;
- the discrete mean of |sin| over M samples per period is
  (2/M)·cot(π/M) = 2/π·(1 − π²/(3M²) + …): rel error 3.3e-8 for M = 1e4,
  tested to rel 1e-7;
- crossing times are interpolated linearly: the error is about
  dt²·|y''|/(8|y'|), 1e-8 s here, tested to 1e-6 s.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from exorehab import metrics as m

DT = 1e-4
PROPS = settings(max_examples=100, deadline=None, derandomize=True, database=None)


def grid(duration: float, dt: float = DT, endpoint: bool = False) -> np.ndarray:
    n = round(duration / dt)
    return np.arange(n + 1 if endpoint else n) * dt


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


# --------------------------------------------------------------------------
# joint tracking: e = A sin(ωt) over two whole periods, 1e4 samples per period

T2 = grid(2.0)  # f = 1 Hz, two periods, endpoint excluded
W = 2 * math.pi


def test_mae_maxe_rmse_of_a_sine_error():
    a = 0.1
    q_des = 0.5 * np.sin(W * T2)
    q = q_des - a * np.sin(W * T2)
    deg = 180 / math.pi
    assert m.mae_deg(q_des, q) == pytest.approx(2 * a / math.pi * deg, rel=1e-7)
    assert m.maxe_deg(q_des, q) == pytest.approx(a * deg, rel=1e-9)
    assert m.rmse(q_des, q) == pytest.approx(a / math.sqrt(2), rel=1e-12)
    assert m.rmse_deg(q_des, q) == pytest.approx(a / math.sqrt(2) * deg, rel=1e-12)


def test_mae_discrete_value_is_the_cotangent_sum():
    # The exact discrete value (2/M) cot(π/M) per unit amplitude, to rounding.
    mm = 10_000
    q_des = np.sin(W * T2)
    expected = 2 / mm / math.tan(math.pi / mm) * 180 / math.pi
    assert m.mae_deg(q_des, np.zeros_like(q_des)) == pytest.approx(expected, rel=1e-11)


def test_prmse_of_a_sine_reference():
    a, b = 0.05, 0.8
    q_des = b * np.sin(W * T2)
    q = q_des - a * np.sin(2 * W * T2 + 0.3)  # another frequency and phase: RMS still a/√2
    assert m.prmse_pct(q_des, q) == pytest.approx(a / math.sqrt(2) / (2 * b) * 100, rel=1e-9)


def test_per_joint_shapes_and_held_joint_prmse_is_nan():
    q_des = np.column_stack([0.8 * np.sin(W * T2), np.full_like(T2, 0.3), 0.2 * np.cos(W * T2)])
    e = np.column_stack([0.1 * np.sin(W * T2), 0.02 * np.cos(W * T2), np.zeros_like(T2)])
    q = q_des - e
    for f in (m.mae_deg, m.maxe_deg, m.prmse_pct, m.rmse, m.rmse_deg):
        out = f(q_des, q)
        assert isinstance(out, np.ndarray) and out.shape == (3,)
        assert isinstance(f(q_des[:, 0], q[:, 0]), float)
        np.testing.assert_allclose(
            out[[0, 2]], [f(q_des[:, 0], q[:, 0]), f(q_des[:, 2], q[:, 2])], rtol=1e-12
        )  # summation order differs
    p = m.prmse_pct(q_des, q)
    assert math.isnan(p[1])  # held joint: no range
    assert p[2] == 0.0
    assert p[0] == pytest.approx(0.1 / math.sqrt(2) / 1.6 * 100, rel=1e-9)
    np.testing.assert_allclose(m.rmse(q_des, q), [0.1 / math.sqrt(2), 0.02 / math.sqrt(2), 0.0], rtol=1e-12)
    assert math.isnan(m.prmse_pct(np.ones(5), np.zeros(5)))


def test_error_sign_does_not_matter():
    q_des = 0.8 * np.sin(W * T2)
    q = q_des - 0.1 * np.sin(3 * W * T2)
    for f in (m.mae_deg, m.maxe_deg, m.rmse):
        assert f(q_des, q) == pytest.approx(f(q, 2 * q - q_des), rel=1e-12)


# --------------------------------------------------------------------------
# norms and RMS (document 002)


def test_rms_error_and_torque_norms():
    a1, a2 = 0.03, 0.01
    e = np.column_stack([a1 * np.sin(W * T2), a2 * np.cos(W * T2)])
    assert m.rms_error_norm(e) == pytest.approx(math.sqrt((a1**2 + a2**2) / 2), rel=1e-12)
    tau = np.column_stack([3.0 * np.sin(W * T2), 4.0 * np.sin(W * T2), np.full_like(T2, 2.0)])
    # ‖τ‖² = 25 sin² + 4 → mean 12.5 + 4
    assert m.rms_torque_norm(tau) == pytest.approx(math.sqrt(16.5), rel=1e-12)
    assert isinstance(m.rms_torque_norm(tau), float)
    # one column: the norm is the plain RMS
    assert m.rms_error_norm(e[:, 0]) == pytest.approx(a1 / math.sqrt(2), rel=1e-12)
    # the squared norm is the sum of the squared per-joint RMS values
    assert m.rms_error_norm(e) ** 2 == pytest.approx(np.sum(m.rms(e) ** 2), rel=1e-12)


def test_rms_per_column():
    x = np.column_stack([2.0 * np.sin(W * T2), np.full_like(T2, -3.0)])
    np.testing.assert_allclose(m.rms(x), [2 / math.sqrt(2), 3.0], rtol=1e-12)
    assert m.rms(x[:, 1]) == pytest.approx(3.0) and isinstance(m.rms(x[:, 1]), float)


# --------------------------------------------------------------------------
# torque and effort


def test_peak_torque():
    tau = np.column_stack([5.0 * np.sin(W * T2), 2.0 * np.cos(W * T2) - 1.0])
    np.testing.assert_allclose(m.peak_torque(tau), [5.0, 3.0], rtol=1e-9)
    assert m.peak_torque(-tau[:, 0]) == pytest.approx(5.0, rel=1e-9)


def test_control_effort_of_sines_over_whole_periods():
    # The trapezoid rule is exact (to rounding) for low-order trigonometric
    # polynomials over whole periods: ∫(A1² sin² + A2² cos²) = (A1² + A2²)·T/2.
    t = grid(2.0, endpoint=True)
    a1, a2 = 3.0, 1.5
    tau = np.column_stack([a1 * np.sin(W * t), a2 * np.cos(W * t)])
    assert m.control_effort(t, tau) == pytest.approx((a1**2 + a2**2) * 2.0 / 2, rel=1e-10)
    assert m.control_effort(t, tau[:, 0]) == pytest.approx(a1**2, rel=1e-10)


def test_control_effort_non_uniform_time():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(1e-3, 1e-2, 300))
    # constant torque: exact for any grid
    tau = np.tile([2.0, -1.0], (t.size, 1))
    assert m.control_effort(t, tau) == pytest.approx(5.0 * (t[-1] - t[0]), rel=1e-12)
    # linear ‖τ‖² = t (τ = √t): the trapezoid rule is exact for linear integrands
    assert m.control_effort(t, np.sqrt(t)) == pytest.approx((t[-1] ** 2 - t[0] ** 2) / 2, rel=1e-12)


def test_chattering_index():
    c = 0.7
    alt = c * (-1.0) ** np.arange(101)
    assert m.chattering_index(alt) == pytest.approx(2 * c, rel=1e-15)
    # A sinusoid with its extrema sampled: Σ|Δτ| is the total variation 4A per
    # period exactly, so the mean is 4A·P/(N−1).
    t = grid(2.0, endpoint=True)
    a = 1.5
    tau = np.column_stack([a * np.sin(W * t), np.full_like(t, 4.0)])
    np.testing.assert_allclose(m.chattering_index(tau), [4 * a * 2 / (t.size - 1), 0.0], rtol=1e-9, atol=1e-15)


def test_hf_energy_share_two_sines():
    dt = 1e-3
    t = grid(2.0, dt)  # 2000 samples, 2 s: 2 Hz and 50 Hz are whole numbers of periods
    a1, a2 = 1.0, 0.2
    x = 3.0 + a1 * np.sin(2 * math.pi * 2 * t) + a2 * np.sin(2 * math.pi * 50 * t + 0.4)
    expected = a2**2 / (a1**2 + a2**2)
    assert m.hf_energy_share(t, x, 10.0) == pytest.approx(expected, rel=1e-10)
    assert m.hf_energy_share(t, x, 100.0) == pytest.approx(0.0, abs=1e-20)
    assert m.hf_energy_share(t, x, 1.0) == pytest.approx(1.0, rel=1e-12)
    two = np.column_stack([x, np.sin(2 * math.pi * 30 * t)])
    np.testing.assert_allclose(m.hf_energy_share(t, two, 10.0), [expected, 1.0], rtol=1e-10)
    # offset in time does not matter
    assert m.hf_energy_share(t + 100.0, x, 10.0) == pytest.approx(expected, rel=1e-8)


def test_hf_energy_share_nyquist_bin_weight():
    # (−1)^k is the Nyquist tone (energy a² per sample); b sin at a bin has b²/2.
    dt = 1e-3
    t = grid(1.0, dt)  # N = 1000, even
    a, b = 0.3, 1.0
    x = a * (-1.0) ** np.arange(t.size) + b * np.sin(2 * math.pi * 5 * t)
    assert m.hf_energy_share(t, x, 100.0) == pytest.approx(a**2 / (a**2 + b**2 / 2), rel=1e-10)


def test_hf_energy_share_constant_is_nan_and_sampling_checked():
    t = grid(1.0, 1e-3)
    out = m.hf_energy_share(t, np.column_stack([np.full_like(t, 2.5), np.sin(2 * math.pi * 40 * t)]), 10.0)
    assert math.isnan(out[0]) and out[1] == pytest.approx(1.0)
    bad = t.copy()
    bad[10] += 1e-5
    with pytest.raises(ValueError, match=r"^t: must be uniformly sampled"):
        m.hf_energy_share(bad, np.sin(t), 10.0)
    for cutoff in (0.0, -1.0, math.nan, "x"):
        with pytest.raises(ValueError, match=r"^cutoff_hz:"):
            m.hf_energy_share(t, np.sin(t), cutoff)


# --------------------------------------------------------------------------
# step response (errata.md "Step metrics")

TS = 0.5  # step time


def first_order(t, tau, initial=0.0, final=1.0, ts=TS):
    return np.where(t >= ts, initial + (final - initial) * (1 - np.exp(-(t - ts) / tau)), initial)


def second_order_z(s, zeta, wn):
    """Unit step response of ωn²/(s² + 2ζωn s + ωn²) at time s ≥ 0."""
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * s) / math.sqrt(1 - zeta**2) * np.sin(wd * s + math.acos(zeta))


def bisect(f, lo, hi, level, iters=100):
    """f increasing on [lo, hi]: the s with f(s) = level."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < level else (lo, mid)
    return 0.5 * (lo + hi)


def test_first_order_step():
    tau = 0.2
    t = grid(3.0)
    r = m.step_metrics(t, first_order(t, tau), TS, 0.0, 1.0)
    assert r["rise_time"] == pytest.approx(tau * math.log(9), abs=1e-6)
    assert r["settling_time"] == pytest.approx(tau * math.log(50), abs=1e-6)
    assert r["overshoot_pct"] == 0.0
    assert math.isnan(r["impulse_deviation_pct"]) and math.isnan(r["disturbance_recovery_time"])
    assert set(r) == {
        "rise_time",
        "settling_time",
        "overshoot_pct",
        "impulse_deviation_pct",
        "disturbance_recovery_time",
    }
    assert all(isinstance(v, float) for v in r.values())
    r5 = m.step_metrics(t, first_order(t, tau), TS, 0.0, 1.0, band=0.05)
    assert r5["settling_time"] == pytest.approx(tau * math.log(20), abs=1e-6)


def test_first_order_negative_step_and_offset():
    tau = 0.2
    t = grid(3.0)
    y = first_order(t, tau, initial=0.4, final=-0.6)
    r = m.step_metrics(t, y, TS, 0.4, -0.6)
    assert r["rise_time"] == pytest.approx(tau * math.log(9), abs=1e-6)
    assert r["settling_time"] == pytest.approx(tau * math.log(50), abs=1e-6)
    assert r["overshoot_pct"] == 0.0


def test_ramp_step_exact():
    # y = clip((t − ts)/T, 0, 1): RT = 0.8 T, ST = 0.98 T, piecewise linear so
    # the interpolated crossings are exact.
    big_t = 0.5
    t = grid(2.0)
    y = np.clip((t - TS) / big_t, 0.0, 1.0)
    r = m.step_metrics(t, y, TS, 0.0, 1.0)
    assert r["rise_time"] == pytest.approx(0.8 * big_t, abs=1e-9)
    assert r["settling_time"] == pytest.approx(0.98 * big_t, abs=1e-9)
    assert r["overshoot_pct"] == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_underdamped_second_order(sign):
    zeta, wn = 0.3, 10.0
    t = grid(4.0)
    s = np.clip(t - TS, 0.0, None)
    initial, step = 0.2, sign * math.radians(60)
    y = initial + step * np.where(t >= TS, second_order_z(s, zeta, wn), 0.0)
    r = m.step_metrics(t, y, TS, initial, initial + step)
    # Overshoot exp(−ζπ/√(1−ζ²)); the sampled peak is within ½|y''|dt² ≈ 5e-7 of it.
    assert r["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), abs=1e-4)
    # Rise time: the response is increasing up to the first peak π/ωd.
    tp = math.pi / (wn * math.sqrt(1 - zeta**2))
    f = lambda x: second_order_z(x, zeta, wn)  # noqa: E731
    assert r["rise_time"] == pytest.approx(bisect(f, 0, tp, 0.9) - bisect(f, 0, tp, 0.1), abs=1e-6)
    # Settling: on the band edge at ST, inside ever after, and within the envelope bound.
    st_ = r["settling_time"]
    assert abs(f(st_) - 1) == pytest.approx(0.02, abs=1e-6)
    later = np.linspace(st_ + 1e-6, 3.5, 200_001)
    assert np.all(np.abs(f(later) - 1) <= 0.02)
    assert st_ <= math.log(1 / (0.02 * math.sqrt(1 - zeta**2))) / (zeta * wn)
    assert st_ > tp


def test_step_with_impulse():
    # Step to 60° at ts (first order, τ = 0.1), then at ti a deviation opposite
    # to the step built by hand: linear to D·step at ti + T1, then decaying as
    # D·exp(−(t − ti − T1)/τ2). Hence OSD = 100 D and
    # DTP = T1 + τ2 ln(D / band).
    final = math.radians(60)
    tau, ti, d, t1, tau2 = 0.1, 3.0, 0.1, 0.05, 0.2
    t = grid(5.0)
    y = first_order(t, tau, 0.0, final)
    s = t - ti
    dev = np.where(s < 0, 0.0, np.where(s < t1, d * s / t1, d * np.exp(-(s - t1) / tau2)))
    y = y - final * dev
    r = m.step_metrics(t, y, TS, 0.0, final, impulse_time=ti)
    assert r["rise_time"] == pytest.approx(tau * math.log(9), abs=1e-6)
    assert r["settling_time"] == pytest.approx(tau * math.log(50), abs=1e-6)  # impulse not counted
    assert r["overshoot_pct"] == 0.0
    assert r["impulse_deviation_pct"] == pytest.approx(100 * d, abs=1e-6)
    assert r["disturbance_recovery_time"] == pytest.approx(t1 + tau2 * math.log(d / 0.02), abs=1e-6)
    # Without the impulse time the whole record is the step window: it ends inside
    # the band, so ST is the recovery instant measured from the step.
    r2 = m.step_metrics(t, y, TS, 0.0, final)
    assert r2["settling_time"] == pytest.approx(ti - TS + r["disturbance_recovery_time"], abs=1e-6)


def test_impulse_within_band_and_never_recovering():
    t = grid(4.0)
    y = first_order(t, 0.1)
    small = y - 0.01 * (t >= 2.0)  # stays within ±2 %
    r = m.step_metrics(t, small, TS, 0.0, 1.0, impulse_time=2.0)
    assert r["disturbance_recovery_time"] == 0.0
    # 1 % plus what is left of the first-order response at 2 s, exp(−15)
    assert r["impulse_deviation_pct"] == pytest.approx(1.0 + 100 * math.exp(-15), abs=1e-9)
    stuck = y - 0.1 * (t >= 2.0)
    r = m.step_metrics(t, stuck, TS, 0.0, 1.0, impulse_time=2.0)
    assert math.isnan(r["disturbance_recovery_time"])
    assert r["impulse_deviation_pct"] == pytest.approx(10.0 + 100 * math.exp(-15), abs=1e-9)


def test_quantities_that_never_happen_are_nan():
    t = grid(3.0)
    half = 0.5 * first_order(t, 0.2)  # never reaches 90 %, never settles at 1
    r = m.step_metrics(t, half, TS, 0.0, 1.0)
    assert math.isnan(r["rise_time"]) and math.isnan(r["settling_time"])
    assert r["overshoot_pct"] == 0.0
    ringing = first_order(t, 0.05) + 0.1 * np.cos(2 * math.pi * 3 * t) * (t >= TS)  # 10 % at the end
    r = m.step_metrics(t, ringing, TS, 0.0, 1.0)
    assert math.isfinite(r["rise_time"]) and math.isnan(r["settling_time"])
    assert r["overshoot_pct"] > 0


def test_step_metrics_per_column():
    t = grid(3.0)
    y = np.column_stack([first_order(t, 0.2, 0.0, 1.0), first_order(t, 0.1, 1.0, -1.0)])
    r = m.step_metrics(t, y, TS, [0.0, 1.0], [1.0, -1.0])
    for k, v in r.items():
        assert isinstance(v, np.ndarray) and v.shape == (2,), k
    np.testing.assert_allclose(r["rise_time"], [0.2 * math.log(9), 0.1 * math.log(9)], atol=1e-6)
    np.testing.assert_allclose(r["settling_time"], [0.2 * math.log(50), 0.1 * math.log(50)], atol=1e-6)
    assert np.all(np.isnan(r["impulse_deviation_pct"]))
    # scalar initial / final broadcast
    y2 = np.column_stack([first_order(t, 0.2), first_order(t, 0.3)])
    r2 = m.step_metrics(t, y2, TS, 0.0, 1.0)
    np.testing.assert_allclose(r2["rise_time"], [0.2 * math.log(9), 0.3 * math.log(9)], atol=1e-6)


def test_step_metrics_validation():
    t = grid(1.0, 1e-3)
    y = first_order(t, 0.1)
    cases = [
        (dict(t=t[::-1]), "t"),
        (dict(t=t[:-1]), "t"),
        (dict(y=np.r_[y[:-1], np.nan]), "y"),
        (dict(step_time=2.0), "step_time"),
        (dict(step_time=math.nan), "step_time"),
        (dict(step_time=t[-1]), "step_time"),
        (dict(impulse_time=0.2), "impulse_time"),
        (dict(impulse_time=1.5), "impulse_time"),
        (dict(impulse_time=TS + 1e-4), "step_time"),  # no samples between step and impulse
        (dict(final=0.0), "final"),
        (dict(final=[1.0, 2.0]), "final"),
        (dict(initial="a"), "initial"),
        (dict(band=0.0), "band"),
        (dict(band=1.0), "band"),
    ]
    for change, name in cases:
        kw = dict(t=t, y=y, step_time=TS, initial=0.0, final=1.0) | change
        with pytest.raises(ValueError, match=rf"^{name}:"):
            m.step_metrics(**kw)


# --------------------------------------------------------------------------
# Cartesian


def test_cartesian_rms():
    x_des = np.column_stack([np.sin(W * T2), np.cos(W * T2), np.full_like(T2, 0.3)])
    e = np.column_stack([0.01 * np.sin(3 * W * T2), 0.02 * np.cos(W * T2), np.full_like(T2, -0.005)])
    out = m.cartesian_rms(x_des, x_des - e)
    assert out.shape == (3,)
    np.testing.assert_allclose(out, [0.01 / math.sqrt(2), 0.02 / math.sqrt(2), 0.005], rtol=1e-10)
    with pytest.raises(ValueError, match=r"^x_des: expected shape \(N, 3\)"):
        m.cartesian_rms(x_des[:, :2], x_des[:, :2])
    with pytest.raises(ValueError, match=r"^x:"):
        m.cartesian_rms(x_des, x_des[:-1])


def test_orientation_rms_constant_rotation():
    t = grid(1.0, 1e-2)
    r_des = rot_z(t) @ rot_x(2 * t) @ rot_y(-0.5 * t)  # an arbitrary moving desired frame
    roll, pitch, yaw = 0.1, -0.2, 0.3
    err = rot_z(np.float64(yaw)) @ rot_y(np.float64(pitch)) @ rot_x(np.float64(roll))
    r = r_des @ err  # so R_desᵀ R = err at every sample
    out = m.orientation_rms_deg(r_des, r)
    assert out.shape == (3,)
    np.testing.assert_allclose(out, np.degrees([0.1, 0.2, 0.3]), rtol=1e-10)
    np.testing.assert_allclose(m.orientation_rms_deg(r_des, r_des), 0.0, atol=1e-12)


def test_orientation_rms_oscillating_roll():
    a = 0.05
    r_err = rot_x(a * np.sin(W * T2))
    out = m.orientation_rms_deg(np.broadcast_to(np.eye(3), r_err.shape), r_err)
    np.testing.assert_allclose(out, [math.degrees(a / math.sqrt(2)), 0.0, 0.0], rtol=1e-10, atol=1e-12)


def test_orientation_validation():
    good = np.tile(np.eye(3), (4, 1, 1))
    reflect = good.copy()
    reflect[:, 2, 2] = -1.0
    scaled = 1.01 * good
    for bad, name in ((reflect, "R"), (scaled, "R"), (good[:, :2], "R"), (good[0], "R")):
        with pytest.raises(ValueError, match=rf"^{name}:"):
            m.orientation_rms_deg(good, bad)
    with pytest.raises(ValueError, match=r"^R_des:"):
        m.orientation_rms_deg(reflect, good)
    with pytest.raises(ValueError, match=r"^R:"):
        m.orientation_rms_deg(good, good[:3])


# --------------------------------------------------------------------------
# summary


def test_tracking_summary():
    q_des = np.column_stack([0.8 * np.sin(W * T2), np.full_like(T2, 0.3)])
    q = q_des - np.column_stack([0.1 * np.sin(W * T2), 0.01 * np.cos(W * T2)])
    tau = np.column_stack([2.0 * np.cos(W * T2), np.full_like(T2, 1.0)])
    s = m.tracking_summary(q_des, q, tau, joint_names=["ie", "fe"])
    assert s["joint_names"] == ["ie", "fe"]
    for key, f in (
        ("mae_deg", m.mae_deg),
        ("maxe_deg", m.maxe_deg),
        ("prmse_pct", m.prmse_pct),
        ("rmse", m.rmse),
    ):
        assert s[key].shape == (2,)
        np.testing.assert_array_equal(s[key], f(q_des, q))
    assert math.isnan(s["prmse_pct"][1])
    assert s["rms_error"] == pytest.approx(math.sqrt((0.1**2 + 0.01**2) / 2), rel=1e-12)
    assert s["rms_torque"] == pytest.approx(math.sqrt(2.0 + 1.0), rel=1e-12)
    np.testing.assert_allclose(s["peak_torque"], [2.0, 1.0], rtol=1e-9)
    np.testing.assert_array_equal(s["chattering"], m.chattering_index(tau))
    one = m.tracking_summary(q_des[:, 0], q[:, 0], tau[:, 0])
    assert one["joint_names"] == ["q0"]
    assert all(one[k].shape == (1,) for k in ("mae_deg", "maxe_deg", "prmse_pct", "rmse", "peak_torque", "chattering"))
    assert isinstance(one["rms_error"], float) and isinstance(one["rms_torque"], float)


def test_tracking_summary_validation():
    q = np.zeros((10, 2))
    with pytest.raises(ValueError, match=r"^tau:"):
        m.tracking_summary(q, q, np.zeros((10, 3)))
    with pytest.raises(ValueError, match=r"^q:"):
        m.tracking_summary(q, q[:, :1], q)
    with pytest.raises(ValueError, match=r"^joint_names:"):
        m.tracking_summary(q, q, q, joint_names=["a"])
    with pytest.raises(ValueError, match=r"^joint_names:"):
        m.tracking_summary(q, q, q, joint_names="ab")
    with pytest.raises(ValueError, match=r"^q_des:"):
        m.tracking_summary(q[:1], q[:1], q[:1])


# --------------------------------------------------------------------------
# input validation shared by every function

PAIR = [m.mae_deg, m.maxe_deg, m.prmse_pct, m.rmse, m.rmse_deg]
SINGLE = [
    (m.rms_error_norm, "e"),
    (m.rms_torque_norm, "tau"),
    (m.rms, "x"),
    (m.peak_torque, "tau"),
    (m.chattering_index, "tau"),
]


@pytest.mark.parametrize("f", PAIR, ids=lambda f: f.__name__)
def test_pair_validation(f):
    good = np.zeros((5, 2))
    bad_inputs = [
        (np.zeros((5, 3)), "q"),  # shape mismatch names the second argument
        (np.zeros(5), "q"),
    ]
    for q, name in bad_inputs:
        with pytest.raises(ValueError, match=rf"^{name}: shape"):
            f(good, q)
    for bad, why in (
        (np.zeros((0, 2)), "at least 1 sample"),
        (np.zeros((5, 2, 1)), "expected shape"),
        (np.zeros((5, 0)), "empty dimension"),
        (np.float64(1.0), "expected shape"),
        (np.r_[np.zeros(4), np.nan], "non-finite"),
        (np.r_[np.zeros(4), np.inf], "non-finite"),
        (np.zeros(5, dtype=complex), "real numbers"),
        (["a", "b"], "real numbers"),
        ([[1.0, 2.0], [3.0]], "numeric array"),
    ):
        with pytest.raises(ValueError, match=rf"^q_des: .*{why}"):
            f(bad, bad)
    with pytest.raises(ValueError, match=r"^q: contains non-finite"):
        f(good, np.full((5, 2), np.nan))


@pytest.mark.parametrize(("f", "name"), SINGLE, ids=lambda x: getattr(x, "__name__", x))
def test_single_validation(f, name):
    for bad in (np.zeros((0, 2)), np.zeros((3, 2, 2)), np.array([1.0, np.nan]), np.zeros(3, dtype=complex)):
        with pytest.raises(ValueError, match=rf"^{name}:"):
            f(bad)


def test_difference_needs_two_samples_and_time_checked():
    with pytest.raises(ValueError, match=r"^tau: needs at least 2"):
        m.chattering_index(np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"^tau: needs at least 2"):
        m.control_effort([0.0], [1.0])
    with pytest.raises(ValueError, match=r"^t: has 3 samples"):
        m.control_effort([0.0, 1.0, 2.0], np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"^t: must be strictly increasing"):
        m.control_effort([0.0, 1.0, 1.0], np.zeros(3))
    with pytest.raises(ValueError, match=r"^t: expected shape \(N,\)"):
        m.hf_energy_share(np.zeros((3, 1)), np.zeros(3), 1.0)
    assert m.chattering_index(np.array([1.0, 3.0])) == 2.0


def test_return_types_follow_input_rank():
    x1 = np.linspace(0, 1, 11)
    x2 = np.column_stack([x1, 2 * x1])
    for f in (m.rms, m.peak_torque, m.chattering_index):
        assert isinstance(f(x1), float)
        assert f(x2).shape == (2,)
    t = np.arange(11) * 0.1
    assert isinstance(m.hf_energy_share(t, x1, 1.0), float)
    assert m.hf_energy_share(t, x2, 1.0).shape == (2,)
    assert isinstance(m.control_effort(t, x2), float)
    # lists are accepted like arrays
    assert m.mae_deg([0.0, 0.0], [math.pi, -math.pi]) == pytest.approx(180.0)


# --------------------------------------------------------------------------
# properties over random data

PAIRS = st.integers(1, 40).flatmap(
    lambda n: st.tuples(
        *(
            hnp.arrays(np.float64, (n, 3), elements=st.floats(-10, 10, allow_nan=False, allow_infinity=False))
            for _ in range(2)
        )
    )
)


@PROPS
@given(PAIRS)
def test_ordering_and_consistency(pair):
    q_des, q = pair
    mae, rmse_d, maxe = m.mae_deg(q_des, q), m.rmse_deg(q_des, q), m.maxe_deg(q_des, q)
    tol = 1e-9 * (1 + maxe)
    assert np.all(mae <= rmse_d + tol) and np.all(rmse_d <= maxe + tol)
    np.testing.assert_allclose(np.radians(rmse_d), m.rmse(q_des, q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(m.rms_error_norm(q_des - q) ** 2, np.sum(m.rmse(q_des, q) ** 2), rtol=1e-9, atol=1e-12)
    assert np.all(m.peak_torque(q) >= m.rms(q) - 1e-12)
