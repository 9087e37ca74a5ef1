"""A memory records the configuration it was built with, and the query side answers with it.

Real SQLite store; the tools read the persisted configuration, so an ablation's memory is answered with its own
thresholds rather than the default's.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from support.scenes import look, obs, session_doc

from ltmem.commands.shipped import Ingestor
from ltmem.config import DEFAULT_CONFIG, Config, config_from_dict, config_to_dict
from ltmem.ingestion.ingestor import load_all
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import queries
from ltmem.tools.memory import Memory

STILL = {"sofa": (0.0, 3.0, 0.5), "shelf": (3.0, 3.0, 1.0), "desk": (3.0, 0.0, 0.7), "fridge": (-2.0, 0.0, 0.9)}


def build(tmp_path: Path, config: Config) -> Path:
    """Four sessions; the mug is 0.7 m away in the last one: a MOVE at a 0.5 m threshold, noise at 0.9 m."""
    paths = []
    for k in range(1, 5):
        rows = [obs(f"{k}/{n}", n, at, look(i)) for i, (n, at) in enumerate(STILL.items())]
        rows.append(obs(f"{k}/mug", "mug", (1.7 if k == 4 else 1.0, 1.0, 0.5), look(9)))
        p = tmp_path / "in" / f"s{k}.json"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(session_doc(k, rows)))
        paths.append(p)
    mem = tmp_path / "mem"
    with SqliteStore(mem) as store:
        Ingestor(store, config=config).ingest(load_all(paths))
    return mem


def fixed(threshold_m: float) -> Config:
    return replace(DEFAULT_CONFIG, use_volatility=False, fixed_motion_threshold_m=threshold_m)


def test_the_configuration_round_trips_and_ignores_fields_it_does_not_know() -> None:
    config = fixed(0.9)
    data = json.loads(json.dumps(config_to_dict(config)))
    data["change"]["a_field_from_a_newer_version"] = 1
    del data["reid"]["top_k"]
    back = config_from_dict(data)
    assert back == replace(config, reid=replace(config.reid, top_k=DEFAULT_CONFIG.reid.top_k))


def test_the_read_side_answers_with_the_tolerance_the_memory_was_built_with(tmp_path: Path) -> None:
    for threshold, moved in ((0.5, True), (0.9, False)):
        mem = build(tmp_path / str(threshold), fixed(threshold))
        with SqliteStore(mem, read_only=True) as store:
            assert store.config("room") == fixed(threshold)
            memory = Memory(store)
            cmp = queries.compare_sessions(memory, "mug", 3, 4)
            events = queries.list_events(memory, object="mug", types=["MOVE"])
        # the write side's decision and the read side's answer agree, at the memory's own threshold
        assert cmp.tolerance_m == threshold
        assert cmp.same_location is (not moved)
        assert bool(events.events) is moved


def test_an_explicit_configuration_overrides_the_persisted_one(tmp_path: Path) -> None:
    mem = build(tmp_path, fixed(0.9))
    with SqliteStore(mem, read_only=True) as store:
        cmp = queries.compare_sessions(Memory(store, config=fixed(0.5)), "mug", 3, 4)
    assert cmp.tolerance_m == 0.5 and cmp.same_location is False


def test_the_export_shows_the_configuration_and_an_older_memory_reads_with_the_default(tmp_path: Path) -> None:
    mem = build(tmp_path, fixed(0.9))
    with SqliteStore(mem) as store:
        (entry,) = store.export().configs
        assert entry["environment"] == "room" and config_from_dict(entry["config"]) == fixed(0.9)
        with store.transaction() as conn:  # a memory written before the configuration was recorded
            conn.execute("UPDATE environments SET config_json = NULL")
        assert store.export().configs == [{"environment": "room", "config": None}]
        assert Memory(store).snapshot("room").config == DEFAULT_CONFIG


def test_a_memory_without_reidentification_answers_a_label_with_its_latest_sighting(tmp_path: Path) -> None:
    mem = build(tmp_path, replace(DEFAULT_CONFIG, use_reid=False))
    with SqliteStore(mem, read_only=True) as store:
        memory = Memory(store)
        snap = memory.snapshot("room")
        assert len(snap.by_key["mug"]) == 4  # one track per sighting
        (latest,) = memory.candidates(snap, "mug")
        assert latest.last_seen_session == 4 and latest.position[0] == 1.7
        (obj,) = queries.get_live(memory, object="mug").objects
        assert obj.track_id == latest.track_id
        # the full method's memory has one mug track, whatever the sightings
    full = build(tmp_path / "full", DEFAULT_CONFIG)
    with SqliteStore(full, read_only=True) as store:
        assert len(Memory(store).snapshot("room").by_key["mug"]) == 1


def test_a_configuration_persisted_before_the_likelihoods_and_limits_were_fields_loads_with_their_defaults(
    tmp_path: Path,
) -> None:
    mem = build(tmp_path, fixed(0.9))
    with SqliteStore(mem) as store:
        with store.transaction() as conn:
            (text,) = conn.execute("SELECT config_json FROM environments WHERE name = 'room'").fetchone()
            older = json.loads(text)
            # what a memory from before these fields records: none of them
            del older["fixed_volatility"]
            del older["change"]["max_residuals"]
            for name in [n for n in older["volatility"] if n.startswith("p_")]:
                del older["volatility"][name]
            conn.execute("UPDATE environments SET config_json = ? WHERE name = 'room'", (json.dumps(older),))
    with SqliteStore(mem, read_only=True) as store:
        loaded = store.config("room")
    assert loaded == fixed(0.9)
    assert loaded is not None and loaded.volatility.p_move_volatile == 0.35 and loaded.change.max_residuals == 16
