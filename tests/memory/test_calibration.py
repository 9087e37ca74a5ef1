"""Appearance calibration: cosines mean what this environment's own data says they mean."""

import numpy as np
import pytest
from support.scenes import look, obs, session

from ltmem.memory.calibration import MAX_POSITIVES, CalibrationSamples, auc_lower_bound, effective_looks
from ltmem.memory.engine import process_session
from ltmem.memory.state import EnvironmentState


def samples(pos: np.ndarray, neg: np.ndarray, comp: np.ndarray | None = None) -> CalibrationSamples:
    return CalibrationSamples(pos.tolist(), neg.tolist(), [] if comp is None else comp.tolist())


def test_separable_distributions_give_a_sharp_monotone_posterior() -> None:
    rng = np.random.default_rng(0)
    cal = samples(rng.normal(0.9, 0.03, 200), rng.normal(0.3, 0.1, 400)).fit()
    assert cal.auc is not None and cal.auc > 0.99
    assert cal.informativeness > 0.9
    assert cal.posterior(0.95) > 0.95 and cal.posterior(0.3) < 0.05
    grid = np.linspace(-1, 1, 81)
    assert np.all(np.diff(cal.posteriors(grid)) >= -1e-12)  # never less likely the same when more similar
    assert 0.4 < (cal.cosine_at(0.5) or 0) < 0.85


def test_overlapping_distributions_make_appearance_weigh_nothing() -> None:
    # CLIP-like: different objects at 0.8, the same object anywhere from 0.6 to 0.95.
    rng = np.random.default_rng(1)
    cal = samples(rng.uniform(0.6, 0.95, 300), rng.normal(0.78, 0.05, 600)).fit()
    assert cal.informativeness < 0.15
    assert abs(cal.posterior(0.8) - 0.5) < 0.3


def test_the_same_object_less_similar_than_other_objects_is_not_rewarded() -> None:
    # An embedder under which look-alikes beat the same object under new light: appearance carries no weight.
    rng = np.random.default_rng(2)
    cal = samples(rng.normal(0.6, 0.05, 300), rng.normal(0.3, 0.1, 300), rng.normal(0.8, 0.03, 300)).fit()
    assert cal.informativeness == 0.0


def test_the_bound_distrusts_a_handful_of_separated_positives_and_trusts_many() -> None:
    # Every positive above every negative: the AUC is 1 however few they are; its lower bound is not.
    bounds = [auc_lower_bound(1.0, n) for n in (1, 2, 6, 20, 200)]
    assert bounds == sorted(bounds) and all(b < 1.0 for b in bounds)
    assert 2 * bounds[1] - 1 < 0.15 and 2 * bounds[2] - 1 > 0.5 and 2 * bounds[4] - 1 > 0.97
    assert auc_lower_bound(0.5, 1000) < 0.5
    rng = np.random.default_rng(3)
    few, many = (samples(rng.normal(0.9, 0.03, n), rng.normal(0.3, 0.1, 400)) for n in (2, 8))
    assert few.fit(bounded=True).informativeness < 0.15
    # Eight separated positives: the bound trusts them (relabelling needs 0.5), the shrinkage not yet.
    assert many.fit().informativeness < 0.5 <= many.fit(bounded=True).informativeness
    overlapping = samples(rng.uniform(0.6, 0.95, 300), rng.normal(0.78, 0.05, 600))
    assert overlapping.fit(bounded=True).informativeness < 0.15


def test_degenerate_samples_carry_no_information() -> None:
    flat = samples(np.full(50, 1.0), np.full(50, 1.0)).fit()
    assert flat.informativeness == 0.0 and abs(flat.posterior(1.0) - 0.5) < 0.05
    assert CalibrationSamples().fit().posterior(0.99) == 0.5
    assert CalibrationSamples([0.9], [], []).fit().informativeness == 0.0


def test_one_session_teaches_nothing_and_appearance_weighs_nothing() -> None:
    s1 = session(1, [obs(f"o{k}", f"thing{k}", (k, 0, 0), look(k)) for k in range(6)])
    out = process_session(EnvironmentState("room"), s1)
    cal = out.state.calibration
    assert cal.positives == [] and cal.negatives == []  # no track yet to compare with
    assert cal.fit().informativeness == 0.0 and cal.fit().posterior(0.99) == 0.5


def test_negatives_are_other_objects_tracks_seen_from_this_sessions_observations() -> None:
    # Six objects seen twice in place: each observation against the five other objects' tracks.
    docs = [session(k, [obs(f"{k}/o{i}", f"thing{i}", (2 * i, 0, 0), look(i)) for i in range(6)]) for k in (1, 2)]
    state = process_session(EnvironmentState("room"), docs[0]).state
    cal = process_session(state, docs[1]).state.calibration
    assert len(cal.positives) == 6 and len(cal.negatives) == 30 and cal.compatible_negatives == []
    expected = sorted(round(float(np.dot(look(i), look(j))), 4) for i in range(6) for j in range(6) if i != j)
    assert sorted(round(x, 4) for x in cal.negatives) == expected


def test_the_sample_is_bounded_and_keeps_the_most_recent() -> None:
    s = CalibrationSamples([0.0] * MAX_POSITIVES, [], []).extended([(1.0, 2.5)] * 10, [(0.5, 1.0)], [])
    assert len(s.positives) == MAX_POSITIVES and s.positives[-10:] == [1.0] * 10
    assert s.looks_of("positives")[-11:] == [1.0] + [2.5] * 10  # samples of older memories count one sighting
    assert CalibrationSamples.from_json(s.to_json()) == s


def test_positives_are_chosen_by_label_and_place_not_by_look() -> None:
    # The mug is unique and stays put: a positive, even though its look changed completely.
    s1 = session(1, [obs("m1", "mug", (0, 0, 0), look(1)), obs("p1", "printer", (3, 0, 0), look(2))])
    s2 = session(2, [obs("m2", "mug", (0.02, 0, 0), look(3)), obs("p2", "printer", (3, 0.01, 0), look(2))])
    state = process_session(EnvironmentState("room"), s1).state
    out = process_session(state, s2)
    pos = sorted(round(x, 3) for x in out.state.calibration.positives)
    assert pos == sorted([round(float(np.dot(look(1), look(3))), 3), 1.0])


def _sightings(rng: np.random.Generator, truth: np.ndarray, n: int, rho: float) -> np.ndarray:
    # Unit vectors whose cosine with one another is rho on average: the truth plus independent noise.
    noise = rng.normal(size=(n, truth.size))
    noise -= np.outer(noise @ truth, truth)
    noise /= np.linalg.norm(noise, axis=1, keepdims=True)
    return np.sqrt(rho) * truth + np.sqrt(1 - rho) * noise


def test_a_track_seen_once_is_judged_by_what_one_sighting_of_it_looks_like() -> None:
    # Running appearances of tracks seen once and seen ten times: the same object's next sighting sits at a
    # higher cosine to the second. Read on one scale, a true match of a once-seen track at a cosine typical for
    # it is not taken for another object because much-seen tracks' matches sit higher.
    rng = np.random.default_rng(3)
    dim, rho, rate = 64, 0.6, 0.3
    objects = rng.normal(size=(400, dim))
    objects /= np.linalg.norm(objects, axis=1, keepdims=True)
    objects = 0.9 * objects[0] + 0.45 * objects  # one class: different objects share a direction
    objects /= np.linalg.norm(objects, axis=1, keepdims=True)
    pos: list[tuple[float, float]] = []
    neg: list[tuple[float, float]] = []
    once: list[float] = []
    for k in range(200):
        blends = 1 if k % 2 else 10
        a, b = objects[2 * k], objects[2 * k + 1]
        seen = _sightings(rng, a, blends + 1, rho)
        appearance = seen[0]
        for x in seen[1:blends]:
            appearance = (1 - rate) * appearance + rate * x
        appearance /= np.linalg.norm(appearance)
        n = effective_looks(blends, rate)
        pos.append((float(seen[blends] @ appearance), n))
        neg.append((float(_sightings(rng, b, 1, rho)[0] @ appearance), n))
        if blends == 1:
            once.append(float(seen[blends] @ appearance))
    fitted = CalibrationSamples().extended(pos, [], neg).fit()
    assert abs(fitted.single_look_cos - rho) < 0.05
    typical = float(np.median(once))
    assert fitted.posterior(typical, looks=1.0) > 0.5
    assert fitted.posterior(typical, looks=effective_looks(10, rate)) < fitted.posterior(typical, looks=1.0)
    # Without the sightings on record (every sample counted as one), the same cosine reads as less likely the same.
    flat = CalibrationSamples([c for c, _ in pos], [], [c for c, _ in neg]).fit()
    assert flat.single_look_cos == 1.0  # no correction
    assert flat.posterior(typical) < fitted.posterior(typical, looks=1.0)


def test_the_single_sighting_cosine_is_read_from_the_positives_not_from_a_few_look_alikes() -> None:
    # Sightings of one object sit at cosine 0.9 to one another; tracks seen once and ten times; a few positives
    # are wrong pairs (a look-alike that replaced the object), and only 14 look-alikes were ever seen apart: too
    # few for their separation to say which correction is right, while the positives show it directly.
    rng = np.random.default_rng(11)
    dim, rho, rate = 64, 0.9, 0.3
    objects = rng.normal(size=(200, dim))
    objects = 0.9 * objects[0] + 0.3 * objects / np.linalg.norm(objects, axis=1, keepdims=True)
    objects /= np.linalg.norm(objects, axis=1, keepdims=True)
    pos: list[tuple[float, float]] = []
    neg: list[tuple[float, float]] = []
    for k in range(60):
        blends = 1 if k % 2 else 10
        seen = _sightings(rng, objects[2 * k], blends + 1, rho)
        appearance = seen[0]
        for x in seen[1:blends]:
            appearance = (1 - rate) * appearance + rate * x
        appearance /= np.linalg.norm(appearance)
        n = effective_looks(blends, rate)
        wrong = k % 20 == 0
        probe = _sightings(rng, objects[2 * k + 1], 1, rho)[0] if wrong else seen[blends]
        pos.append((float(probe @ appearance), n))
        if k < 14:
            neg.append((float(_sightings(rng, objects[2 * k + 1], 1, rho)[0] @ appearance), n))
    fitted = CalibrationSamples().extended(pos, [], neg).fit()
    assert abs(fitted.single_look_cos - rho) < 0.03


def test_no_gain_from_blending_is_invented_where_the_positives_show_none() -> None:
    # An embedder whose sighting noise does not average out: much-seen tracks match no better than once-seen ones.
    rng = np.random.default_rng(4)
    looks = np.where(np.arange(300) % 2 == 0, 1.0, effective_looks(10, 0.3))
    pos = [(float(c), float(n)) for c, n in zip(rng.normal(0.8, 0.04, 300), looks, strict=True)]
    neg = [(float(c), float(n)) for c, n in zip(rng.normal(0.7, 0.04, 300), looks, strict=True)]
    fitted = CalibrationSamples().extended(pos, neg, []).fit()
    assert fitted.single_look_cos > 0.9
    assert abs(fitted.posterior(0.78, looks=5.0) - fitted.posterior(0.78, looks=1.0)) < 0.1


def test_effective_looks_of_a_running_appearance() -> None:
    assert effective_looks(0, 0.3) == 1.0 and effective_looks(1, 0.3) == 1.0
    assert effective_looks(2, 0.3) == pytest.approx(1 / (0.7**2 + 0.3**2))
    assert effective_looks(3, 0.3) == pytest.approx(1 / (0.49**2 + 0.21**2 + 0.3**2))
    assert effective_looks(200, 0.3) == pytest.approx((2 - 0.3) / 0.3)
    assert effective_looks(5, 1.0) == 1.0  # the appearance is the last sighting
