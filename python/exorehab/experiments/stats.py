"""A claimed ranking judged with an effect size and its uncertainty.

A claim says controller ``better`` has lower values than ``worse`` on some
metrics. Every (task, joint, metric) the two share is a *cell*; its samples
are the trials of the experiment's subjects, each with its repetitions
(seeds), run for both controllers on the same plant and seed, so they pair.

- **Effect size** of a cell: the ratio of means, better / worse, over the
  subjects (each subject the mean of its repetitions). Below 1: ``better``
  is better by that factor.
- **Uncertainty**: a two-stage (cluster) bootstrap — subjects resampled with
  replacement, then each chosen subject's repetitions — ``BOOTSTRAP``
  resamples, seeded from the experiment's seed, percentile interval (no
  interpolation between resamples, so a ratio of inf stays inf) at
  ``CONFIDENCE``. Resampling subjects, not trials, keeps a subject's seeds
  (which share its arm) from counting as independent evidence.
- **Verdict**: ``holds`` when the whole interval is below 1, ``reversed``
  above 1, ``no detectable difference`` when it contains 1. With fewer than
  ``MIN_SUBJECTS`` subjects there is no interval and the verdict is ``not
  enough samples`` (a quick run).
- **The claim as a whole**: the geometric mean of its cells' ratios (each
  clipped to [1/1000, 1000]), with the same bootstrap (each resample shares its subjects across the cells, so the
  cells' correlation is kept), and the same three-way verdict.

A value that is not finite (a step never reached, so its rise time is
undefined) counts as +inf: later than any finite value. A ratio of two
infinite (or two zero) means is 1: neither did better.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

BOOTSTRAP = 2000  # resamples: the percentile interval's endpoints move by < 1 % between seeds
CONFIDENCE = 0.95
MIN_SUBJECTS = 3  # a bootstrap over fewer clusters has almost no distinct resamples
HOLDS, REVERSED, NO_DIFFERENCE, TOO_FEW = "holds", "reversed", "no detectable difference", "not enough samples"


@dataclass(frozen=True)
class Judged:
    """A ratio better/worse with its interval and verdict (``n``: subjects)."""

    ratio: float
    low: float
    high: float
    verdict: str
    n: int


def _ratio(b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Ratio of means along the last axis; inf/inf and 0/0 are 1."""
    mb, mw = b.mean(axis=-1), w.mean(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = mb / mw
    same = (mb == mw) | (np.isinf(mb) & np.isinf(mw))
    return np.where(same, 1.0, r)


def _verdict(low: float, high: float, n: int) -> str:
    if n < MIN_SUBJECTS:
        return TOO_FEW
    if high < 1.0:
        return HOLDS
    if low > 1.0:
        return REVERSED
    return NO_DIFFERENCE


def _finite_or_inf(x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    return np.where(np.isfinite(a), a, math.inf)


def judge(cells: list[tuple[list[list[float]], list[list[float]]]], seed: int) -> tuple[list[Judged], Judged]:
    """Each cell is (better, worse): per subject, the values of its
    repetitions (the same subjects, in the same order, in every cell). The
    per-cell judgements and the pooled one (geometric mean of the cells)."""
    if not cells:
        raise ValueError("judge: no cells")
    n = len(cells[0][0])
    if any(len(b) != n or len(w) != n for b, w in cells):
        raise ValueError("judge: every cell needs the same subjects for both controllers")
    reps = min(min(len(x) for x in b + w) for b, w in cells)
    # (cells, subjects, repetitions); subjects with more repetitions keep their first `reps`.
    bb = np.stack([np.stack([_finite_or_inf(x[:reps]) for x in b]) for b, _ in cells])
    ww = np.stack([np.stack([_finite_or_inf(x[:reps]) for x in w]) for _, w in cells])
    point = _ratio(bb.mean(axis=2), ww.mean(axis=2))  # per cell: mean over subjects of the subjects' means
    pooled_point = _geomean(point[None, :])[0]
    if n < MIN_SUBJECTS:
        per = [Judged(float(r), math.nan, math.nan, TOO_FEW, n) for r in point]
        return per, Judged(float(pooled_point), math.nan, math.nan, TOO_FEW, n)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xB007]))
    subj = rng.integers(0, n, size=(BOOTSTRAP, n))  # stage 1: subjects
    rep = rng.integers(0, reps, size=(BOOTSTRAP, n, reps))  # stage 2: each chosen subject's repetitions
    sb = np.take_along_axis(bb[:, subj, :], rep[None], axis=3).mean(axis=3)  # (cells, B, n)
    sw = np.take_along_axis(ww[:, subj, :], rep[None], axis=3).mean(axis=3)
    boot = _ratio(sb, sw)  # (cells, B)
    alpha = (1.0 - CONFIDENCE) / 2.0
    per = []
    for k, r in enumerate(point):
        lo, hi = np.quantile(boot[k], [alpha, 1.0 - alpha], method="inverted_cdf")
        per.append(Judged(float(r), float(lo), float(hi), _verdict(lo, hi, n), n))
    pooled = _geomean(boot.T)
    lo, hi = np.quantile(pooled, [alpha, 1.0 - alpha], method="inverted_cdf")
    return per, Judged(float(pooled_point), float(lo), float(hi), _verdict(lo, hi, n), n)


#: A cell's ratio enters the claim's geometric mean clipped to [1/CLIP, CLIP]: a cell
#: where one controller scores 0 (no overshoot, never left the band) is a large win,
#: not an infinite one that would erase every other cell.
CLIP = 1000.0


def _geomean(ratios: np.ndarray) -> np.ndarray:
    """Geometric mean along the last axis of the ratios clipped to [1/CLIP, CLIP]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.log(np.clip(ratios, 1.0 / CLIP, CLIP))
    return np.exp(lg.mean(axis=-1))


def describe(j: Judged) -> str:
    """'0.54 [0.49, 0.61]' (or '0.54' without an interval)."""
    if math.isnan(j.low):
        return f"{j.ratio:.3g}"
    return f"{j.ratio:.3g} [{j.low:.3g}, {j.high:.3g}]"
