"""Calibrated appearance evidence: what a cosine similarity means, learned per environment from its own data.

Embedders differ: under one, the same object across sessions sits at cosine 0.95 and different objects at 0.3;
under another (CLIP-like), different objects of a class sit at 0.8 and the same object under new light at 0.6.
No absolute cosine threshold fits both, so the memory learns the meaning from two samples it can trust:

- negatives: an observation and a track that is certainly another object, because another observation of the
  same session is that track's unambiguous match (below); label-compatible pairs, the confusions
  re-identification must avoid, are kept apart and weigh more once there are enough. Like the positives, they
  compare an observation with a track's running appearance, the cosine that scoring compares;
- positives: unambiguous matches with a track seen in the previous session: the only observation of its labels
  for the only track of its labels, wherever it now stands (so that objects that moved, and were seen against
  another background or light, are in the sample too); or an observation with exactly one label-compatible
  track within the track's motion tolerance and no other compatible track or observation within three times
  that distance. Chosen by labels and geometry only, never by appearance, so the sample is not biased by the
  decisions it calibrates.

From the two samples (class-balanced), the ratio of their kernel densities (on Fisher's z = atanh(cos)), made
monotone, gives P(same object | cosine) at even prior odds: that posterior is the E3 score. The samples' ROC AUC
measures how informative appearance is here; its weight in the evidence combination is scaled by `informativeness` =
(2 AUC - 1), shrunk while there are few positives. The reading against objects of other labels (what relabelling
asks, `bounded`) takes instead the AUC one standard deviation below its mean, read as the share of n_pos trials the
positives won (a Beta posterior from a uniform prior): it trusts a clear separation sooner (relabelling needs 0.5:
the shrinkage reaches it at eleven well-separated positives, the bound at six or seven) and still distrusts a
handful of positives that happen to sit above every negative. The shrinkage stays for the reading among look-alikes:
trusted as early, the authors' real crops of moved objects, which sit lower than their first positives, split tracks
in the look-alike replays (docs/evaluation.md). Where the distributions overlap, appearance's weight falls to zero
by itself and re-identification rests on label and geometry alone; with one session only (no positives yet) it is
zero.

A track's running appearance blends its sightings, so it is less noisy the more often the track was seen: the
same object's next sighting sits at a higher cosine to a track seen ten times than to one seen once, and so does a
look-alike's. Each sample therefore records how many independent sightings its track's appearance amounts to
(`effective_looks`). Under independent sighting noise a cosine against a blend of n sightings is the
single-sighting one times sqrt(n / (1 + (n - 1) rho)), rho being the cosine between two single sightings of one
object (`single_look_cos`; the blend's noise shrinks with n). Every cosine, sampled or scored, is brought back to
one sighting before the posterior is read, so a track seen once is judged by what a sighting of it can look like.
rho is measured on the positives: each implies one (the root of cos = rho / sqrt(rho + (1 - rho) / n)), and their
median is robust to a wrong pair among them. It stays 1 (no correction) where the positives' cosines do not grow
with their tracks' sightings (a constant fits them better than the blending curve): an embedder whose sighting
noise does not average out gains nothing from blending. (Choosing rho by the samples' AUC instead picked values
far from the positives' own, 0.25 where they showed 0.9, on the few look-alike negatives it had to go by.)

Samples are bounded (the most recent are kept), so the calibration follows an embedder or a light that drifts
over months; the store persists them with the memory. The two samples are chosen from each session by
`ltmem.memory.samples`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

MAX_POSITIVES = 2000
MAX_NEGATIVES = 4000
POSITIVE_PRIOR = 10.0
"""Pseudo-count of positives: informativeness is shrunk by n / (n + POSITIVE_PRIOR)."""
COMPATIBLE_PRIOR = 2.0
"""Label-compatible negatives weigh alpha = m / (m + COMPATIBLE_PRIOR) of the negative distribution: they are
the confusions that matter (every candidate has a compatible label), and few of them soon outweigh the rest."""

Sample = tuple[float, float]
"""(cosine, effective looks of the track's appearance)."""
KINDS = ("positives", "negatives", "compatible_negatives")


@dataclass
class CalibrationSamples:
    """The persisted state: recent cosines of each kind, oldest first."""

    positives: list[float] = field(default_factory=list)
    negatives: list[float] = field(default_factory=list)
    compatible_negatives: list[float] = field(default_factory=list)
    looks: dict[str, list[float]] = field(default_factory=dict)
    """Per kind ("positives", ...): the effective sightings of each sample's track appearance, aligned with the
    cosines; a kind without a list (memories from before it was recorded) counts one sighting per sample."""

    def looks_of(self, kind: str) -> list[float]:
        values: list[float] = getattr(self, kind)
        return self.looks.get(kind) or [1.0] * len(values)

    def extended(
        self,
        positives: list[Sample],
        negatives: list[Sample],
        compatible: list[Sample],
    ) -> CalibrationSamples:
        """These samples with new (cosine, effective looks) pairs appended, the oldest beyond the bounds dropped."""
        out = CalibrationSamples()
        for kind, new, bound in (
            ("positives", positives, MAX_POSITIVES),
            ("negatives", negatives, MAX_NEGATIVES),
            ("compatible_negatives", compatible, MAX_NEGATIVES),
        ):
            setattr(out, kind, (getattr(self, kind) + [c for c, _ in new])[-bound:])
            out.looks[kind] = (self.looks_of(kind) + [n for _, n in new])[-bound:]
        return out

    def of_other_labels(self) -> CalibrationSamples:
        """These samples without the label-compatible negatives: what a cosine means against objects of other
        labels (the question when an observation may be a track under another name)."""
        out = CalibrationSamples(list(self.positives), list(self.negatives), [])
        out.looks = {k: list(v) for k, v in self.looks.items() if k != "compatible_negatives"}
        return out

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {kind: [round(x, 4) for x in getattr(self, kind)] for kind in KINDS}
        out["looks"] = {kind: [round(x, 3) for x in self.looks[kind]] for kind in KINDS if kind in self.looks}
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any] | None) -> CalibrationSamples:
        data = data or {}
        pos, neg, comp = ([float(x) for x in data.get(kind, [])] for kind in KINDS)
        out = cls(pos, neg, comp)
        for kind, values in (data.get("looks") or {}).items():
            if kind in KINDS and len(values) == len(getattr(out, kind)):
                out.looks[kind] = [float(x) for x in values]
        return out

    def fit(self, bounded: bool = False) -> Calibration:
        return Calibration.fit(self, bounded)

    def fit_across_labels(self) -> Calibration:
        """The reading against objects of other labels that relabelling asks: without the label-compatible
        negatives, its informativeness from the AUC's lower bound."""
        return self.of_other_labels().fit(bounded=True)


def effective_looks(looks: int, rate: float) -> float:
    """How many independent sightings a running appearance that blended `looks` embeddings, each moving it
    `rate` of the way, amounts to: 1 / (sum of squared weights). Bounded by (2 - rate) / rate."""
    if looks <= 1 or rate >= 1.0:
        return 1.0
    keep = (1.0 - rate) ** (looks - 1)  # the first sighting's weight; the k-th later one weighs rate (1-rate)^(looks-k)
    squares = keep**2 + rate**2 * (1.0 - keep**2) / (1.0 - (1.0 - rate) ** 2)
    return 1.0 / squares


def _to_one_look(cosines: np.ndarray, looks: np.ndarray, rho: float) -> np.ndarray:
    """Cosines against blends of `looks` sightings, as they would be against one sighting (rho: the cosine
    between two single sightings of one object)."""
    return np.asarray(cosines * np.sqrt((1.0 + (looks - 1.0) * rho) / looks))


def _implied_rho(cosines: np.ndarray, looks: np.ndarray) -> np.ndarray:
    """The single-sighting cosine rho under which a sighting sits at each cosine to a blend of `looks` sightings of
    its object: the root of cosine = rho / sqrt(rho + (1 - rho) / looks)."""
    c2, inv = np.maximum(cosines, 1e-3) ** 2, 1.0 / looks
    return np.asarray((c2 * (1.0 - inv) + np.sqrt((c2 * (1.0 - inv)) ** 2 + 4.0 * c2 * inv)) / 2.0)


def _single_look_cos(samples: CalibrationSamples) -> float:
    """rho, measured on the positives: the median of what each implies (robust to a wrong pair among them), if
    the positives' cosines do grow with their tracks' sightings as blending predicts; 1 (no correction) if a
    cosine that does not depend on the sightings fits them better (an embedder whose sighting noise does not
    average out gains nothing from blending, and the correction must not invent a gain). Both readings have one
    parameter, so the better fit (least absolute deviation) decides."""
    cos = np.asarray(samples.positives, dtype=np.float64)
    looks = np.asarray(samples.looks_of("positives"), dtype=np.float64)
    if not len(cos) or np.all(looks <= 1.0):
        return 1.0
    rho = float(np.clip(np.median(_implied_rho(cos, looks)), 0.05, 1.0))
    blended = rho / np.sqrt(rho + (1.0 - rho) / looks)
    if np.sum(np.abs(cos - blended)) < np.sum(np.abs(cos - np.median(cos))):
        return rho
    return 1.0


GRID = np.linspace(-1.0, 1.0, 201)
"""Cosines at which the posterior is tabulated (and linearly interpolated between)."""
Z_CLIP = 0.999


def _density(z: np.ndarray, w: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """A weighted Gaussian kernel density on `grid`, bandwidth by Silverman's rule on the sample itself."""
    n = len(z)
    mean = float(np.sum(w * z) / np.sum(w))
    std = math.sqrt(float(np.sum(w * (z - mean) ** 2) / np.sum(w)))
    spread = max(std, 0.05 * (float(z.max() - z.min()) or 1.0), 1e-3)
    h = 1.06 * spread * n ** (-0.2)
    d = (grid[:, None] - z[None, :]) / h
    return np.asarray(np.exp(-0.5 * d * d) @ w / (h * math.sqrt(2 * math.pi)))


def _monotone(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The closest non-decreasing sequence in weighted least squares (pool-adjacent-violators)."""
    blocks: list[list[float]] = []  # [mean, weight, count]
    for v, w in zip(values, weights, strict=True):
        blocks.append([float(v), float(w), 1.0])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            m2, w2, c2 = blocks.pop()
            m1, w1, c1 = blocks.pop()
            blocks.append([(m1 * w1 + m2 * w2) / (w1 + w2), w1 + w2, c1 + c2])
    return np.concatenate([np.full(int(c), m) for m, _, c in blocks])


def auc_lower_bound(auc: float, n_pos: int) -> float:
    """The AUC one standard deviation below its mean, read as the share of `n_pos` trials the positives won (a
    Beta posterior from a uniform prior): near the AUC with many positives, well below it with a few, even when
    every one of them sits above every negative (where the usual standard errors of an AUC are zero)."""
    a, b = auc * n_pos + 1.0, (1.0 - auc) * n_pos + 1.0
    return a / (a + b) - math.sqrt(a * b / ((a + b) ** 2 * (a + b + 1.0)))


def _auc(pos: np.ndarray, neg: np.ndarray, neg_w: np.ndarray) -> float:
    """P(positive cosine > negative cosine) with weighted negatives (ties count one half)."""
    order = np.argsort(neg)
    neg, neg_w = neg[order], neg_w[order]
    cum = np.concatenate([[0.0], np.cumsum(neg_w)])
    below = cum[np.searchsorted(neg, pos, side="left")]
    upto = cum[np.searchsorted(neg, pos, side="right")]
    return float(np.mean(below + 0.5 * (upto - below)) / cum[-1])


@dataclass(frozen=True)
class Calibration:
    """The fitted map cosine -> P(same object), and how much appearance may weigh here."""

    knots_cos: tuple[float, ...] = ()
    knots_posterior: tuple[float, ...] = ()
    informativeness: float = 0.0
    """In [0, 1]: (2 AUC - 1) shrunk by the number of positives; the factor on appearance's weight."""
    auc: float | None = None
    positives: int = 0
    negatives: int = 0
    compatible_negatives: int = 0
    floor: float = 0.0
    """Posteriors are kept in [floor, 1 - floor]: a finite sample never makes one cosine certain."""
    single_look_cos: float = 1.0
    """rho: the cosine between two single sightings of one object, as the samples' separation chooses it (1: no
    correction)."""

    @classmethod
    def fit(cls, samples: CalibrationSamples, bounded: bool = False) -> Calibration:
        """`bounded`: informativeness from the AUC's lower bound (`auc_lower_bound`) instead of the shrinkage."""

        def arr(values: list[float]) -> np.ndarray:
            return np.asarray(values, dtype=np.float64)

        n_pos, n_neg, n_comp = len(samples.positives), len(samples.negatives), len(samples.compatible_negatives)
        if n_pos == 0 or n_neg + n_comp == 0:
            return cls(positives=n_pos, negatives=n_neg, compatible_negatives=n_comp)
        alpha = n_comp / (n_comp + COMPATIBLE_PRIOR) if n_neg else 1.0
        neg_w = np.concatenate([np.full(n_neg, (1.0 - alpha) / max(n_neg, 1)), np.full(n_comp, alpha / max(n_comp, 1))])
        # Every cosine as against a single sighting, so that tracks seen once and tracks seen often share a scale.
        rho = _single_look_cos(samples)
        pos, neg_all, comp = (
            _to_one_look(arr(getattr(samples, kind)), arr(samples.looks_of(kind)), rho) for kind in KINDS
        )
        neg = np.concatenate([neg_all, comp])
        auc = _auc(pos, neg, neg_w)
        if bounded:
            informativeness = max(0.0, 2.0 * auc_lower_bound(auc, n_pos) - 1.0)
        else:
            informativeness = max(0.0, 2.0 * auc - 1.0) * n_pos / (n_pos + POSITIVE_PRIOR)
        # Class-balanced density ratio on Fisher's z = atanh(cos), smoothed by kernels (so that a cosine just
        # outside the few positives seen so far is uncertain, not impossible), then made monotone.
        zg = np.arctanh(np.clip(GRID, -Z_CLIP, Z_CLIP))
        f_pos = _density(np.arctanh(np.clip(pos, -Z_CLIP, Z_CLIP)), np.full(n_pos, 1.0 / n_pos), zg)
        f_neg = _density(np.arctanh(np.clip(neg, -Z_CLIP, Z_CLIP)), neg_w, zg)
        # Where neither sample reaches, the posterior returns to even odds (a small density floor on both), and
        # the monotone fit weighs each cosine by how much data lies there.
        eps = 1e-3 * float(max(f_pos.max(), f_neg.max()))
        post = (f_pos + eps) / (f_pos + f_neg + 2 * eps)
        post = _monotone(post, f_pos + f_neg + 2 * eps)
        floor = 1.0 / (min(n_pos, n_neg + n_comp) + 2.0)
        post = np.clip(post, floor, 1.0 - floor)
        return cls(
            knots_cos=tuple(round(float(c), 6) for c in GRID),
            knots_posterior=tuple(round(float(m), 6) for m in post),
            informativeness=round(float(informativeness), 6),
            auc=round(auc, 6),
            positives=n_pos,
            negatives=n_neg,
            compatible_negatives=n_comp,
            floor=floor,
            single_look_cos=round(rho, 6),
        )

    def one_look(self, cosine: float, looks: float = 1.0) -> float:
        """A cosine against a track appearance of `looks` effective sightings, as against a single sighting."""
        if looks <= 1.0:
            return cosine
        return cosine * math.sqrt((1.0 + (looks - 1.0) * self.single_look_cos) / looks)

    def posterior(self, cosine: float, looks: float = 1.0) -> float:
        """P(same object | cosine) at even prior odds, for a track appearance of `looks` effective sightings;
        0.5 (no information) before any calibration."""
        if not self.knots_cos:
            return 0.5
        # The knots are GRID's evenly spaced cosines: interpolate by index, no search.
        x = (min(1.0, max(-1.0, self.one_look(cosine, looks))) + 1.0) * (len(GRID) - 1) / 2.0
        k = min(int(x), len(GRID) - 2)
        a, b = self.knots_posterior[k], self.knots_posterior[k + 1]
        return float(a + (b - a) * (x - k))

    def posteriors(self, cosines: np.ndarray) -> np.ndarray:
        if not self.knots_cos:
            return np.full(np.shape(cosines), 0.5)
        return np.interp(cosines, self.knots_cos, self.knots_posterior)

    def cosine_at(self, posterior: float) -> float | None:
        """The smallest cosine (against a track seen once) whose posterior reaches `posterior` (None when none
        does)."""
        for c, p in zip(self.knots_cos, self.knots_posterior, strict=True):
            if p >= posterior:
                return c
        return None

    def summary(self) -> dict[str, Any]:
        """What `ltmem export` and the judge show of the calibration."""
        even = self.cosine_at(0.5)
        return {
            "positives": self.positives,
            "negatives": self.negatives,
            "compatible_negatives": self.compatible_negatives,
            "auc": self.auc,
            "informativeness": self.informativeness,
            "cosine_at_even_odds": None if even is None else round(even, 4),
            "single_look_cos": round(self.single_look_cos, 4),
            "curve": [
                [round(c, 3), round(self.posterior(c), 3)] for c in (-0.5, 0.0, 0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0)
            ]
            if self.knots_cos
            else [],
        }
