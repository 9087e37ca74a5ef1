"""The structural integrity check: a robust rigid fit of the session's frame error against stable tracks."""

import math

import numpy as np
import pytest
from support.scenes import obs, session

from ltmem.config import AlignmentConfig, Config
from ltmem.memory.anchor_noise import anchor_noise
from ltmem.memory.engine import process_session
from ltmem.memory.frame import in_frame
from ltmem.memory.integrity import RigidCorrection, check
from ltmem.memory.labels import LabelMatcher
from ltmem.memory.state import EnvironmentState, TrackState
from ltmem.memory.vouching import vouches
from ltmem.models import EventType, IntegrityStatus, Observation, Status

LABELS = ["fridge", "sofa", "printer", "shelf", "desk", "cabinet", "white board", "sink", "oven"]
CENTRE = np.array([4.0, 3.0, 0.0])


def stable_room(labels: list[str], places: np.ndarray, session: int = 1) -> EnvironmentState:
    """Stable tracks T0001... of these labels at these places, last set in `session`."""
    state = EnvironmentState("room", last_session=session, last_applied_session=session)
    for k, label in enumerate(labels):
        tid = f"T{k + 1:04d}"
        state.tracks[tid] = TrackState(tid, label, 1, 0.05, 0.05, Status.PRESENT, tuple(places[k]), session)  # type: ignore[arg-type]
    return state


def room(n: int = 9, seed: int = 0) -> tuple[EnvironmentState, np.ndarray]:
    """Stable tracks spread over an 8 x 6 m room."""
    rng = np.random.default_rng(seed)
    places = np.column_stack([rng.uniform(0.5, 7.5, n), rng.uniform(0.5, 5.5, n), rng.uniform(0.2, 1.0, n)])
    return stable_room(LABELS[:n], places), places


def observe(places: np.ndarray, corr: RigidCorrection | None, noise: float, seed: int) -> list[Observation]:
    rng = np.random.default_rng(seed)
    pts = places + rng.normal(0, noise, places.shape)
    if corr is not None:
        pts = corr.apply(pts - CENTRE) + CENTRE  # the frame error turns about the room's centre
    return [Observation(id=f"o{k}", label=LABELS[k], centroid=tuple(p)) for k, p in enumerate(pts)]  # type: ignore[arg-type]


def run_check(observations: list[Observation], state: EnvironmentState, **kw: object):  # type: ignore[no-untyped-def]
    return check(state, observations, LabelMatcher(), AlignmentConfig(**kw), seed=7)  # type: ignore[arg-type]


@pytest.mark.parametrize("shift", [0.5, 0.8, 1.5, 3.0])
def test_a_shifted_session_is_held_with_its_estimated_shift(shift: float) -> None:
    state, places = room()
    corr = RigidCorrection(0.0, (shift * math.cos(1.0), shift * math.sin(1.0), 0.02))
    out = run_check(observe(places, corr, 0.05, 1), state)
    assert out.status is IntegrityStatus.HELD
    assert out.shift_m == pytest.approx(shift, abs=0.08)
    assert out.anchors >= 8


@pytest.mark.parametrize("yaw_deg", [3.0, 6.0, 15.0])
def test_a_yaw_error_without_shift_is_held_with_its_estimated_rotation(yaw_deg: float) -> None:
    state, places = room()
    out = run_check(observe(places, RigidCorrection(math.radians(yaw_deg), (0.0, 0.0, 0.0)), 0.05, 2), state)
    assert out.status is IntegrityStatus.HELD
    assert out.yaw_deg == pytest.approx(yaw_deg, abs=0.8)


@pytest.mark.parametrize("up", [0, 1])
def test_a_yaw_about_the_frames_own_vertical_is_held_whichever_axis_is_up(up: int) -> None:
    # The authors' labs are y up: a yaw error there turns the floor plan (x, z) about y. Fitted about z, a 15 degree
    # error in them was held in 3 of 16 sessions; about the vertical their places show, in all 16.
    state, places = room()
    for t, p in zip(state.tracks.values(), in_frame(places, up), strict=True):
        t.position = tuple(p)  # type: ignore[assignment]

    def session_in_frame(corr: RigidCorrection | None, seed: int) -> list[Observation]:
        seen = observe(places, corr, 0.05, seed)
        pts = in_frame(np.array([o.centroid for o in seen]), up)
        return [o.model_copy(update={"centroid": tuple(p)}) for o, p in zip(seen, pts, strict=True)]

    bad = session_in_frame(RigidCorrection(math.radians(6.0), (0.0, 0.0, 0.0)), 2)
    out = run_check(bad, state)
    assert out.status is IntegrityStatus.HELD and out.yaw_deg == pytest.approx(6.0, abs=0.8), out.details()
    assert out.details()["up_axis"] == "xyz"[up]
    assert out.correction is not None and out.correction.up_axis == up
    # The correction is in the frame's own axes: undone, the session lands on the memory's places.
    back = out.correction.undo(np.array([o.centroid for o in bad]))
    assert np.median(np.linalg.norm(back - in_frame(places, up), axis=1)) < 0.15
    for seed in range(5):
        healthy = run_check(session_in_frame(None, 300 + seed), state)
        assert healthy.status is IntegrityStatus.VERIFIED, healthy.details()


def test_a_correction_turns_about_its_own_vertical_axis() -> None:
    corr = RigidCorrection(math.radians(90.0), (0.0, 0.0, 0.0), up_axis=1)
    p = np.array([[1.0, 2.0, 0.0]])
    # About +y, right-handed: z goes to x, x goes to -z; y stays.
    assert np.allclose(corr.apply(p), [[0.0, 2.0, -1.0]], atol=1e-12)
    assert np.allclose(corr.undo(corr.apply(p)), p, atol=1e-12)


def test_healthy_sessions_are_verified_with_their_residual() -> None:
    state, places = room()
    for seed in range(20):
        out = run_check(observe(places, None, 0.08, 100 + seed), state)
        assert out.status is IntegrityStatus.VERIFIED, out.details()
        assert out.residual_m is not None and out.residual_m < 0.3


def test_a_third_of_the_anchors_really_moving_changes_nothing() -> None:
    state, places = room()
    moved = places.copy()
    moved[[1, 4, 7]] += np.array([[1.2, -0.8, 0], [-1.5, 0.3, 0], [0.4, 1.9, 0]])
    assert run_check(observe(moved, None, 0.05, 3), state).status is IntegrityStatus.VERIFIED
    corr = RigidCorrection(math.radians(4.0), (0.6, -0.3, 0.0))
    out = run_check(observe(moved, corr, 0.05, 4), state)
    assert out.status is IntegrityStatus.HELD and out.yaw_deg == pytest.approx(4.0, abs=1.0)


def test_a_frame_error_is_held_when_nearly_half_the_anchors_really_moved() -> None:
    # 4 of 9 anchors moved: the 5 that did not are a majority of what the session shows, and no other frame explains
    # them. A frame error must explain most of the session (the 50% breakdown point of a robust fit), not 60% of it:
    # in a much-changed room a misaligned session was unverifiable, was applied, and then held the healthy next one.
    state, places = room()
    moved = places.copy()
    moved[[0, 2, 5, 8]] += np.array([[1.2, -0.8, 0], [-1.5, 0.3, 0], [0.4, 1.9, 0], [-0.9, -1.1, 0]])
    assert run_check(observe(moved, None, 0.05, 8), state).status is IntegrityStatus.VERIFIED
    out = run_check(observe(moved, RigidCorrection(0.0, (1.0, -0.4, 0.0)), 0.05, 9), state)
    assert out.status is IntegrityStatus.HELD and out.shift_m == pytest.approx(1.08, abs=0.1), out.details()


def test_objects_that_moved_under_either_frame_do_not_outvote_a_frame_error() -> None:
    # 5 of 9 anchors moved and the session is shifted: the identity explains none of it, the shift the 4 that stayed.
    # Those 5 moved under either reading, so they say nothing between the two frames.
    state, places = room()
    moved = places.copy()
    moved[[0, 2, 4, 5, 8]] += np.array([[1.2, -0.8, 0], [-1.5, 0.3, 0], [0.4, 1.9, 0], [-0.9, -1.1, 0], [1.6, 1.0, 0]])
    shift = RigidCorrection(0.0, (0.8, 0.3, 0.0))
    out = run_check(observe(moved, shift, 0.05, 10), state)
    assert out.status is IntegrityStatus.HELD and out.anchors == 4, out.details()
    # Four distinct objects moved alike (a table and what stood on it) while five stayed: a healthy session.
    group = places.copy()
    group[[0, 2, 4, 5]] += np.array([0.8, 0.3, 0.0])
    assert run_check(observe(group, None, 0.05, 11), state).status is IntegrityStatus.VERIFIED


def look_alike_room() -> tuple[EnvironmentState, np.ndarray, list[str]]:
    """Pairs of look-alikes and one fridge: no correspondence but the fridge's is label-unique."""
    labels = ["mug", "mug", "chair", "chair", "crate", "crate", "lamp", "lamp", "fridge"]
    places = np.array([[1, 1], [6, 5], [2, 4], [7, 1.5], [3.5, 0.8], [5, 3.5], [0.8, 5], [4, 5.2], [7.2, 4]])
    places = np.column_stack([places, np.full(len(places), 0.5)])
    return stable_room(labels, places), places, labels


def test_a_frame_error_look_alikes_agree_on_is_held_when_the_memorys_frame_explains_nothing() -> None:
    # A much-changed room (4 of 9 objects gone, 4 new) observed 0.7 m off: the memory's frame explains none of the
    # session, one shift explains the 5 that stayed. Only the fridge is label-unique, so the look-alikes' rule (60% of
    # the session) called it unverifiable, the session was applied, and the healthy one after it was held. With the
    # identity explaining too little to be verified, the choice is between a frame that five objects agree on and
    # none; that frame maps no remembered look-alike onto another, so it is not the memory's own symmetry.
    state, places, labels = look_alike_room()
    rng = np.random.default_rng(3)
    stay = [0, 2, 4, 6, 8]
    pts = places[stay] + rng.normal(0, 0.03, (5, 3)) + [0.1, 0.7, 0.0]
    seen = [Observation(id=f"o{j}", label=labels[j], centroid=tuple(p)) for j, p in zip(stay, pts, strict=True)]  # type: ignore[arg-type]
    new = [("mug", (3.0, 2.5, 0.5)), ("chair", (5.5, 0.5, 0.5)), ("crate", (1.5, 2.5, 0.5)), ("lamp", (6.5, 2.5, 0.5))]
    seen += [Observation(id=f"n{k}", label=lab, centroid=c) for k, (lab, c) in enumerate(new)]  # type: ignore[arg-type]
    out = run_check(seen, state)
    assert out.held and out.anchors == 5 and out.shift_m == pytest.approx(0.71, abs=0.1), out.details()
    # The same session in the memory's own frame is verified on the five.
    back = [o.model_copy(update={"centroid": tuple(np.subtract(o.centroid, [0.1, 0.7, 0.0]))}) for o in seen[:5]]
    out = run_check(back + seen[5:], state)
    assert out.status is IntegrityStatus.VERIFIED and out.anchors == 5, out.details()


def test_the_verdict_not_its_reading_must_survive_dropping_an_anchor() -> None:
    # Five anchors, a 5 degree yaw about a point 2.5 m beside them: mostly a 0.18 m shift at their centroid. The full
    # fit reads a yaw; without one of the five the lever arm is short and the same error reads as a shift. Requiring
    # each reading to survive on its own missed it (and such misses in the stress suite were 1 in 10 at 3-5 degrees).
    state, places = room(5, 0)
    pivot = places.mean(axis=0) + [2.5, 0.0, 0.0]
    rng = np.random.default_rng(100)
    pts = RigidCorrection(math.radians(5.0), (0.0, 0.0, 0.0)).apply(places + rng.normal(0, 0.05, places.shape) - pivot)
    seen = [Observation(id=f"o{k}", label=LABELS[k], centroid=tuple(p + pivot)) for k, p in enumerate(pts)]  # type: ignore[arg-type]
    out = run_check(seen, state)
    assert out.held and out.yaw_deg == pytest.approx(5.2, abs=0.5) and out.shift_m < 0.3, out.details()
    assert run_check(observe(places, None, 0.05, 200), state).status is IntegrityStatus.VERIFIED


def test_places_set_once_by_an_unverifiable_session_are_not_anchors() -> None:
    # Session 3 could not be checked and was misaligned by 1 m: the six objects it saw moved on its word. Compared with
    # those places, the healthy session 4 looks shifted by -1 m; compared with the three places it did not set, it is
    # verified. Seen again, such a place is an anchor like any other.
    state, places = room()
    state.last_session = state.last_applied_session = 3
    for k, t in enumerate(state.tracks.values()):
        if k < 6:
            t.position = tuple(places[k] + [1.0, 0.0, 0.0])  # type: ignore[assignment]
            t.last_seen_session, t.support = 3, 1
    healthy = observe(places, None, 0.05, 12)
    assert run_check(healthy, state).held
    state.unverified_sessions = frozenset({3})
    out = run_check(healthy, state)
    assert out.status is IntegrityStatus.VERIFIED and out.anchors == 3, out.details()
    for t in list(state.tracks.values())[:6]:
        t.support = 2
    assert run_check(healthy, state).held


def test_a_session_verified_on_a_shift_it_could_not_show_does_not_vouch_for_its_places() -> None:
    # Six anchors whose history shows ~40 cm of noise, seen 0.45 m off: the estimate reaches tau_align (0.3 m) but is
    # not significant, so the session is verified without being shown aligned. Its places wait to be seen again.
    state, places = room(6)
    for t in state.tracks.values():
        t.residuals_m = [0.6] * 8
    config = AlignmentConfig()
    unsure = run_check(observe(places, RigidCorrection(0.0, (0.45, 0.0, 0.0)), 0.2, 1), state).details()
    assert unsure["status"] == "verified" and unsure["shift_m"] >= config.tau_align_m, unsure
    assert not vouches(unsure, config)
    healthy = run_check(observe(places, None, 0.05, 1), state).details()
    assert healthy["status"] == "verified" and healthy["shift_m"] < config.tau_align_m
    assert vouches(healthy, config)
    # A held session sets no place; an unverifiable one vouches for nothing.
    precise, places9 = room()
    held = run_check(observe(places9, RigidCorrection(0.0, (1.0, 0.0, 0.0)), 0.05, 1), precise).details()
    assert held["status"] == "held" and vouches(held, config)
    few, places2 = room(n=2)
    assert not vouches(run_check(observe(places2, None, 0.02, 5), few).details(), config)


def test_too_few_anchors_is_unverifiable_and_passes() -> None:
    state, places = room(n=2)
    out = run_check(observe(places, RigidCorrection(0.0, (1.0, 0.0, 0.0)), 0.02, 5), state)
    assert out.status is IntegrityStatus.UNVERIFIABLE and not out.held and "fewer than 3" in out.reason


def test_precise_anchors_need_less_evidence_than_noisy_ones() -> None:
    # 2 degrees: held when stable objects are known to sit within 2 cm, not when their own history shows 20 cm.
    state, places = room()
    obs_ = observe(places, RigidCorrection(math.radians(2.0), (0.0, 0.0, 0.0)), 0.02, 6)
    for t in state.tracks.values():
        t.residuals_m = [0.035] * 8  # displacements in unchanged sessions (per-axis ~2 cm)
    assert check(state, obs_, LabelMatcher(), AlignmentConfig(), seed=1).held
    for t in state.tracks.values():
        t.residuals_m = [0.35] * 8  # per-axis ~20 cm
    assert not check(state, obs_, LabelMatcher(), AlignmentConfig(), seed=1).held


def test_realign_applies_the_correction_and_processes_the_session() -> None:
    names = LABELS[:6]
    places = {n: (1.0 + k, 1.0 + (k % 3), 0.5) for k, n in enumerate(names)}
    s1 = session(1, [obs(f"{n}1", n, places[n]) for n in names])
    s2 = session(2, [obs(f"{n}2", n, places[n]) for n in names])
    corr = RigidCorrection(math.radians(5.0), (0.8, -0.4, 0.0))
    bad = {n: tuple(corr.apply(np.array([p]))[0]) for n, p in places.items()}
    moved = dict(bad, sofa=tuple(corr.apply(np.array([[5.0, 5.0, 0.5]]))[0]))
    s3 = session(3, [obs(f"{n}3", n, moved[n]) for n in names])
    config = Config(alignment=AlignmentConfig(realign=True))
    state = EnvironmentState("room")
    outs = []
    for s in (s1, s2, s3):
        out = process_session(state, s, config=config)
        state, outs = out.state, [*outs, out]
    third = outs[2]
    assert third.record.integrity["status"] == "realigned" and not third.record.held
    assert third.record.integrity["yaw_deg"] == pytest.approx(5.0, abs=0.2)
    types = {(e.track_id, e.type) for e in third.events}
    sofa = next(t.track_id for t in state.tracks.values() if t.label == "sofa")
    assert (sofa, EventType.MOVE) in types  # the real change inside the corrected session is detected
    assert sum(1 for _, t in types if t is EventType.MOVE) == 1
    assert np.allclose(state.tracks[sofa].position, (5.0, 5.0, 0.5), atol=1e-6)


def test_a_shift_of_exactly_tau_is_caught_not_left_to_a_coin_flip() -> None:
    # 0.3 m is the paper's tau_align: an estimate scattering around it must still hold the session every time.
    state, places = room()
    held = 0
    for seed in range(10):
        angle = 0.7 * seed
        corr = RigidCorrection(0.0, (0.3 * math.cos(angle), 0.3 * math.sin(angle), 0.0))
        held += run_check(observe(places, corr, 0.05, 200 + seed), state).held
    assert held == 10


def test_a_verified_session_records_the_smallest_error_it_would_have_held() -> None:
    state, places = room()
    precise = run_check(observe(places, None, 0.02, 8), state).details()
    noisy = run_check(observe(places, None, 0.15, 8), state).details()
    assert precise["status"] == noisy["status"] == "verified"
    # A shift of tau (0.3 m) is always within reach; noisier anchors need a larger yaw.
    assert 0 < precise["detectable_shift_m"] <= 0.3 and 0 < noisy["detectable_shift_m"] <= 0.3
    assert 0 < precise["detectable_yaw_deg"] < noisy["detectable_yaw_deg"]
    # The figure is honest: an error a little above it is held, one well below it is not.
    yaw = math.radians(precise["detectable_yaw_deg"])
    assert run_check(observe(places, RigidCorrection(1.5 * yaw, (0.0, 0.0, 0.0)), 0.02, 8), state).held
    assert not run_check(observe(places, RigidCorrection(0.3 * yaw, (0.0, 0.0, 0.0)), 0.02, 8), state).held


def test_noisy_anchors_do_not_hide_a_yaw_that_precise_ones_show() -> None:
    # Large objects whose centroid wanders 0.3 m would explain a 6 degree error as noise under one common radius;
    # judged against each anchor's own noise, the precise half still shows it.
    state, places = room()
    tracks = sorted(state.tracks.values(), key=lambda t: t.track_id)
    for k, t in enumerate(tracks):
        t.residuals_m = [0.05, 0.06, 0.04] if k % 2 else [0.45, 0.5, 0.4]
    rng = np.random.default_rng(9)
    pts = places + rng.normal(0, 1, places.shape) * np.array([[0.03 if k % 2 else 0.25] for k in range(len(places))])
    corr = RigidCorrection(math.radians(6.0), (0.0, 0.0, 0.0))
    pts = corr.apply(pts - CENTRE) + CENTRE
    observations = [Observation(id=f"o{k}", label=LABELS[k], centroid=tuple(p)) for k, p in enumerate(pts)]  # type: ignore[arg-type]
    out = run_check(observations, state)
    assert out.held and out.yaw_deg == pytest.approx(6.0, abs=1.5), out.details()


def test_a_session_registered_the_wrong_way_round_is_held_and_can_be_corrected() -> None:
    # A 180 degree flip about the room's centre carries objects across the room, beyond any local search.
    state, places = room()
    flip = RigidCorrection(math.pi, (0.0, 0.0, 0.0))
    out = run_check(observe(places, flip, 0.03, 11), state)
    assert out.held and abs(out.yaw_deg) == pytest.approx(180.0, abs=1.0), out.details()
    assert out.correction is not None
    back = out.correction.undo(np.array([o.centroid for o in observe(places, flip, 0.03, 11)]))
    assert np.abs(back - places).max() < 0.15


def test_a_lattice_of_look_alikes_with_half_the_bays_changed_is_not_mistaken_for_a_shift() -> None:
    # A car park: one label on a regular grid, so a shift by one bay lands many cars on other cars.
    bays = np.array([(2.6 * i, 5.0 * j, 0.7) for i in range(6) for j in range(4)])
    state = EnvironmentState("park", last_session=1, last_applied_session=1)
    rng = np.random.default_rng(12)
    parked = rng.choice(len(bays), size=16, replace=False)
    for k, b in enumerate(parked):
        tid = f"T{k + 1:04d}"
        state.tracks[tid] = TrackState(tid, "car", 1, 0.9, 0.9, Status.PRESENT, tuple(bays[b]), 1)  # type: ignore[arg-type]
        state.tracks[tid].residuals_m = [0.2, 0.3, 0.25]
    for trial in range(5):
        stay = rng.choice(parked, size=8, replace=False)
        free = np.setdiff1d(np.arange(len(bays)), stay)
        now = np.concatenate([stay, rng.choice(free, size=8, replace=False)])
        pts = bays[now] + rng.normal(0, 0.15, (len(now), 3)) * np.array([1, 1, 0.1])
        observations = [Observation(id=f"c{k}", label="car", centroid=tuple(p)) for k, p in enumerate(pts)]  # type: ignore[arg-type]
        out = run_check(observations, state)
        assert not out.held, (trial, out.details())


def test_anchors_without_a_history_take_the_noise_the_environment_shows_for_their_size() -> None:
    tracks = [TrackState(f"T{k}", "x", 1, 0.1, 0.1, Status.PRESENT, (0.0, 0.0, 0.0), 1) for k in range(7)]
    small, large = [0.05, 0.04, 0.06], [0.5, 0.45, 0.55]
    for t, hist in zip(tracks, [small, small, large, large, large, [], [0.4]], strict=True):
        t.residuals_m = hist
    sizes = [0.3, 0.35, 2.0, 1.8, 2.2, 0.3, 0.3]
    noise, samples = anchor_noise(tracks, sizes, 0.1, 0.01)
    assert samples == 15
    # The two new small anchors (no history, one residual) take a small object's noise, not the median's.
    assert noise[5] == pytest.approx(noise[0], rel=0.3) and noise[6] == pytest.approx(noise[0], rel=0.3)
    assert noise[2] > 5 * noise[5]
    # Without extents nothing says how large they are: they take the median of the anchors with a history.
    blind, _ = anchor_noise(tracks, [None] * 7, 0.1, 0.01)
    assert blind[5] == pytest.approx(np.median(blind[:5]))
    # With no history anywhere, the prior.
    for t in tracks:
        t.residuals_m = []
    assert anchor_noise(tracks, sizes, 0.1, 0.01) == (pytest.approx(np.full(7, 0.1)), 0)


def test_a_yaw_that_only_new_small_anchors_show_precisely_is_held_when_observations_carry_extents() -> None:
    # Four sofas and shelves with a noisy history, two small objects with a precise one, three small ones new
    # this memory: judged against the median noise (a sofa's) the new ones cannot show a 5 degree error.
    state, places = room()
    tracks = sorted(state.tracks.values(), key=lambda t: t.track_id)
    big = {0, 1, 3, 5}
    for k, t in enumerate(tracks):
        t.residuals_m = [0.45, 0.5, 0.4] if k in big else ([0.04, 0.05] if k in (2, 4) else [])
    rng = np.random.default_rng(21)
    pts = places + rng.normal(0, 1, places.shape) * np.array([[0.25 if k in big else 0.02] for k in range(9)])
    corr = RigidCorrection(math.radians(5.0), (0.0, 0.0, 0.0))
    pts = corr.apply(pts - CENTRE) + CENTRE

    def observations(with_extent: bool) -> list[Observation]:
        return [
            Observation(
                id=f"o{k}",
                label=LABELS[k],
                centroid=tuple(p),  # type: ignore[arg-type]
                extent=((2.0, 0.9, 0.8) if k in big else (0.3, 0.2, 0.2)) if with_extent else None,
            )
            for k, p in enumerate(pts)
        ]

    assert not run_check(observations(False), state).held
    out = run_check(observations(True), state)
    assert out.held and out.yaw_deg == pytest.approx(5.0, abs=1.5), out.details()


def test_a_third_session_is_judged_by_what_the_second_showed_of_each_size() -> None:
    # Two sessions in, every anchor has one displacement: not enough for its own noise, but the six large objects
    # wander 0.25 m and the three small ones 2 cm. Against the 0.3 m prior the large ones explain nothing and no
    # frame can be told; learned by size from those single displacements, a 0.6 m shift is held, an aligned
    # session not.
    state, places = room()
    tracks = sorted(state.tracks.values(), key=lambda t: t.track_id)
    big = {0, 1, 2, 3, 5, 6}
    for k, t in enumerate(tracks):
        t.residuals_m = [0.4 if k in big else 0.03]
    rng = np.random.default_rng(4)
    for shift, held in ((0.6, True), (0.0, False)):
        pts = places + rng.normal(0, 1, places.shape) * np.array([[0.25 if k in big else 0.02] for k in range(9)])
        pts = RigidCorrection(0.0, (shift, 0.0, 0.0)).apply(pts)
        observations = [
            Observation(
                id=f"o{k}",
                label=LABELS[k],
                centroid=tuple(p),  # type: ignore[arg-type]
                extent=(2.0, 0.9, 0.8) if k in big else (0.3, 0.2, 0.2),
            )
            for k, p in enumerate(pts)
        ]
        out = run_check(observations, state)
        assert out.held is held, out.details()
        if held:
            assert out.shift_m == pytest.approx(shift, abs=0.15)


BAYS = np.array([(2.6 * i, 5.0 * j, 0.7) for i in range(8) for j in range(4)])


def changed_car_park(seed: int) -> tuple[EnvironmentState, list[Observation]]:
    """A healthy session of a much-changed car park: 12 remembered cars, of which 3 stayed; 3 other cars took
    remembered cars' bays and 8 took free ones. Positions wander 0.2 m within a bay, as the history says."""
    rng = np.random.default_rng(seed)
    state = EnvironmentState("park", last_session=1, last_applied_session=1)
    parked = rng.choice(len(BAYS), size=12, replace=False)
    for k, b in enumerate(parked):
        tid = f"T{k + 1:04d}"
        place = tuple(BAYS[b] + np.r_[rng.normal(0, 0.2, 2), 0])
        state.tracks[tid] = TrackState(tid, "car", 1, 0.9, 0.9, Status.PRESENT, place, 1)  # type: ignore[arg-type]
        history = np.linalg.norm(rng.normal(0, 0.28, (int(rng.integers(2, 4)), 2)), axis=1)
        state.tracks[tid].residuals_m = [round(float(d), 3) for d in history]
    stay = rng.choice(parked, size=3, replace=False)
    taken = rng.choice(np.setdiff1d(parked, stay), size=3, replace=False)
    free = rng.choice(np.setdiff1d(np.arange(len(BAYS)), parked), size=8, replace=False)
    now = np.concatenate([stay, taken, free])
    pts = BAYS[now] + np.column_stack([rng.normal(0, 0.2, (len(now), 2)), rng.normal(0, 0.02, len(now))])
    return state, [Observation(id=f"c{k}", label="car", centroid=tuple(p)) for k, p in enumerate(pts)]  # type: ignore[arg-type]


def test_a_much_changed_car_park_almost_never_holds_a_healthy_session() -> None:
    # When only the few unchanged cars fit the identity, re-fitting them must not recruit look-alikes into a
    # frame error no hypothesis could make stand (4 of these 300 sessions were held that way). What remains is the
    # test's own false-alarm rate: five cars whose offsets happen to point one way.
    held = [seed for seed in range(300) if run_check(*reversed(changed_car_park(seed))).held]
    assert len(held) <= 1, held


def test_a_frame_error_that_maps_the_memory_onto_itself_needs_that_much_more_evidence() -> None:
    # A shift by one bay lands remembered cars on other remembered cars: in this session it explains 9 cars
    # against the identity's 5, no more than the memory's own symmetry explains. Found among 1,000 such sessions.
    state, observations = changed_car_park(977)
    out = run_check(observations, state)
    assert not out.held, out.details()
    # A real frame error of one bay in the same car park, every car still there, is held all the same.
    rng = np.random.default_rng(5)
    places = np.array([t.position for t in state.tracks.values()])
    pts = places + np.column_stack([rng.normal(0, 0.2, (len(places), 2)), np.zeros(len(places))]) + [2.6, 0, 0]
    shifted = [Observation(id=f"c{k}", label="car", centroid=tuple(p)) for k, p in enumerate(pts)]  # type: ignore[arg-type]
    out = run_check(shifted, state)
    assert out.held and out.shift_m == pytest.approx(2.6, abs=0.2), out.details()


MOVED_ALIKE_LABELS = LABELS + ["bookcase"]


def moved_alike(seed: int) -> tuple[EnvironmentState, list[Observation]]:
    """A healthy session of a room of ten objects, three of them precisely placed and seven wandering 0.15 m (as
    their histories say), in which three objects were pushed 0.35-0.5 m the same way."""
    rng = np.random.default_rng(seed)
    n = len(MOVED_ALIKE_LABELS)
    places = np.column_stack([rng.uniform(0.5, 7.5, n), rng.uniform(0.5, 5.5, n), rng.uniform(0.2, 1.0, n)])
    sigma = np.where(np.arange(n) % 4 == 0, 0.03, 0.15)
    state = stable_room(MOVED_ALIKE_LABELS, places, session=3)
    for track, s in zip(state.tracks.values(), sigma, strict=True):
        track.residuals_m = [round(float(np.linalg.norm(rng.normal(0, s, 3))), 3) for _ in range(3)]
    pts = places + rng.normal(0, 1, places.shape) * sigma[:, None] * np.array([1.0, 1.0, 0.2])
    angle = rng.uniform(0, 2 * math.pi)
    pushed = rng.choice(n, size=3, replace=False)
    pts[pushed] += np.array([math.cos(angle), math.sin(angle), 0]) * rng.uniform(0.35, 0.5)
    seen = zip(MOVED_ALIKE_LABELS, pts, strict=True)
    return state, [Observation(id=f"o{k}", label=lab, centroid=tuple(p)) for k, (lab, p) in enumerate(seen)]  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [371, 460, 701])
def test_objects_the_memorys_frame_explains_speak_against_a_frame_error(seed: int) -> None:
    # A frame shifted about 0.35 m explains the three pushed objects and the wandering ones; only the precise ones,
    # which the memory's own frame explains, speak against it. Tested on its own inliers the shift was significant
    # and the session held; tested on what either frame explains, it is verified. Over 1,000 such sessions (this
    # generator) 12 were held before and 6 are now. Found among those 1,000.
    state, observations = moved_alike(seed)
    out = run_check(observations, state)
    assert out.status is IntegrityStatus.VERIFIED, out.details()
