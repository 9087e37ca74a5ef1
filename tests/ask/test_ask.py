"""`ltmem ask`: the taxonomy's question forms, reworded questions the router has never seen, the JSON output,
an end-to-end run on a simulated memory, and the LLM agent loop against a scripted OpenAI-compatible server.

The taxonomy runs over a real memory of the scripted lab and parking lot (`support.scripted`); track ids are
the engine's, resolved by label."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from support.scripted import shared_scripted_memory, track_ids

from ltmem.errors import AmbiguousError, LtMemError, NotFoundError
from ltmem.evals import metrics
from ltmem.evals.llm_endpoint import Reply, ScriptedEndpoint
from ltmem.llm.client import LlmClient, LlmConfig
from ltmem.models import ask_json_schema
from ltmem.store.sqlite import SqliteStore
from ltmem.tools import registry
from ltmem.tools.ask import ask
from ltmem.tools.memory import Memory
from ltmem.tools.router import session_refs, unsupported
from ltmem.tools.tokens import count_tokens

TRAJECTORY = [
    {"session": 1, "present": False, "position": None},
    {"session": 2, "present": True, "position": [1.0, 7.0, 0.0]},
    {"session": 3, "present": True, "position": [1.0, 7.0, 0.0]},
    {"session": 4, "present": True, "position": [3.0, 7.0, 0.0]},
    {"session": 5, "present": True, "position": [3.0, 7.0, 0.0]},
    {"session": 6, "present": False, "position": None},
    *({"session": k, "present": True, "position": [0.0, 6.0, 0.0]} for k in range(7, 11)),
]

# (question, environment, type, answer): the taxonomy forms over the scripted lab and parking lot. The
# answers of most_moved and most_stable also name the track ids (of the leader and its ties), which the test adds
# from the memory: the fridge, the printer and the white chair never changed after the first session.
TAXONOMY: list[tuple[str, str, str, dict[str, Any]]] = [
    ("When did the scissors first appear?", "lab", "first_appearance", {"session": 3}),
    (
        "What happened to the robot dog at Session 6?",
        "lab",
        "event_at",
        {"session": 6, "event": "MOVE", "from": [0.0, 0.0, 0.0], "to": [2.0, 1.0, 0.0]},
    ),
    ("Did the brown basket move at Session 6?", "lab", "moved_at", {"value": True}),
    ("Was the vacuum in the room at Session 9?", "lab", "present_at", {"value": False}),
    ("Did the green chair come back at Session 9?", "lab", "reappeared_at", {"value": True}),
    ("Did the fridge stay in place at Session 4?", "lab", "stayed_at", {"value": True}),
    ("Where has the blue tote bag been across all sessions?", "lab", "trajectory", {"positions": TRAJECTORY}),
    ("How many times did the robot dog move?", "lab", "move_count", {"count": 2}),
    (
        "Which object moved most frequently?",
        "lab",
        "most_moved",
        {"object": "brown basket", "count": 4, "ties": []},
    ),
    (
        "Which object is the most stable?",
        "lab",
        "most_stable",
        {"object": "fridge", "count": 0, "ties": ["printer", "white chair"]},
    ),
    ("When was the last time the white board moved?", "lab", "last_move", {"session": 7}),
    ("Was the robot dog in the same location in S1 and S10?", "lab", "same_location", {"value": False}),
    ("Where is the green chair now?", "lab", "current_location", {"position": [2.95, 0.89, 0.25], "as_of_session": 10}),
    ("Can I use the printer as a navigation landmark?", "lab", "landmark", {"value": True}),
    (
        "Where was the robot dog at Session 7?",
        "lab",
        "current_location",
        {"position": [2.0, 1.0, 0.0], "as_of_session": 7},
    ),
    ("When should I go if I want to find a parking spot?", "parking", "quietest_session", {"session": 4, "ties": []}),
    ("When is it hardest to find a place to park?", "parking", "busiest_session", {"session": 5, "ties": []}),
]

# Reworded questions, written apart from the router's prototypes: (question, environment, type).
PARAPHRASES: list[tuple[str, str, str]] = [
    ("Which visit was the first one where the scissors were detected?", "lab", "first_appearance"),
    ("Since which session have the scissors been around?", "lab", "first_appearance"),
    ("Tell me what occurred with the robot dog during session 6.", "lab", "event_at"),
    ("What was going on with the robot dog in S6?", "lab", "event_at"),
    ("Was the brown basket moved to a new spot in session 6?", "lab", "moved_at"),
    ("Did the brown basket get relocated during S6?", "lab", "moved_at"),
    ("Did the vacuum cleaner exist in the room in the ninth session?", "lab", "present_at"),
    ("Could the robot spot the vacuum at session 9?", "lab", "present_at"),
    ("Was the green chair back again in session 9?", "lab", "reappeared_at"),
    ("Did the green chair return in S9?", "lab", "reappeared_at"),
    ("Did the fridge keep still in Session 4?", "lab", "stayed_at"),
    ("Was the fridge sitting where it had been in session 4?", "lab", "stayed_at"),
    ("Was the robot dog at an identical position in session 1 and session 10?", "lab", "same_location"),
    ("Compare the robot dog's place in S1 with S10: same spot?", "lab", "same_location"),
    ("Is the printer fixed enough to localize against?", "lab", "landmark"),
    ("Should the robot trust the printer as a reference for navigation?", "lab", "landmark"),
    ("How many relocations did the robot dog have?", "lab", "move_count"),
    ("What's the total number of times the robot dog was moved?", "lab", "move_count"),
    ("Which item gets moved around the most?", "lab", "most_moved"),
    ("What is the object with the highest number of moves?", "lab", "most_moved"),
    ("Which object hardly ever changes?", "lab", "most_stable"),
    ("What is the least mobile object?", "lab", "most_stable"),
    ("What was the most recent session in which the white board moved?", "lab", "last_move"),
    ("When did the white board last get moved?", "lab", "last_move"),
    ("Where's the green chair at the moment?", "lab", "current_location"),
    ("Tell me the green chair's latest position.", "lab", "current_location"),
    ("Show me everywhere the blue tote bag has been, session by session.", "lab", "trajectory"),
    ("What positions did the blue tote bag occupy over the sessions?", "lab", "trajectory"),
    ("At which visit was the parking lot packed the most?", "parking", "busiest_session"),
    ("When was parking the most difficult?", "parking", "busiest_session"),
    ("When are there the most open parking spaces?", "parking", "quietest_session"),
    ("Which session was best for finding a free spot to park?", "parking", "quietest_session"),
]

# A second batch, written after the router's cue words were last changed and never tuned against.
PARAPHRASES_2: list[tuple[str, str, str]] = [
    ("In what session did the robot dog make its first appearance?", "lab", "first_appearance"),
    ("Describe the robot dog's change in session 6.", "lab", "event_at"),
    ("Did someone carry the brown basket elsewhere in session 6?", "lab", "moved_at"),
    ("Was the vacuum cleaner still in the lab at S9?", "lab", "present_at"),
    ("Did the green chair turn up again at session 9?", "lab", "reappeared_at"),
    ("In session 4, was the fridge left untouched?", "lab", "stayed_at"),
    ("Between S1 and S10, did the robot dog keep the same position?", "lab", "same_location"),
    ("Is the printer a good landmark for the robot?", "lab", "landmark"),
    ("Count how often the white board was relocated.", "lab", "move_count"),
    ("Name the object that was moved most.", "lab", "most_moved"),
    ("Which object almost never moves?", "lab", "most_stable"),
    ("When did the scissors change position for the last time?", "lab", "last_move"),
    ("Where can I find the fridge right now?", "lab", "current_location"),
    ("Give me the full position history of the robot dog.", "lab", "trajectory"),
    ("Which session had the fullest car park?", "parking", "busiest_session"),
    ("When is the best time to get a parking space?", "parking", "quietest_session"),
]

# A third batch, written after the cue words for elsewhere / undisturbed / absent / fewest free were added and run
# once, never tuned against: 21 of 22 (the router before that change: 20 of 22; 21 of 22 again after prototypes
# were added for moved_at, stayed_at, disappearance, stable_set and the car park).
PARAPHRASES_3: list[tuple[str, str, str]] = [
    ("When was the white board first recorded?", "lab", "first_appearance"),
    ("How did things go for the brown basket in session 6?", "lab", "event_at"),
    ("Did anybody move the robot dog at S6?", "lab", "moved_at"),
    ("Was there a vacuum cleaner in session 9?", "lab", "present_at"),
    ("Did the green chair show up again in the ninth session?", "lab", "reappeared_at"),
    ("Did the fridge hold its position during S4?", "lab", "stayed_at"),
    ("Did the robot dog sit in the same place at session 1 and session 10?", "lab", "same_location"),
    ("Can the robot navigate using the printer as a fixed point?", "lab", "landmark"),
    ("How many times has the brown basket changed location?", "lab", "move_count"),
    ("Which object is moved around most often?", "lab", "most_moved"),
    ("Which object stays the most still?", "lab", "most_stable"),
    ("When was the robot dog moved last?", "lab", "last_move"),
    ("Where is the scissors located now?", "lab", "current_location"),
    ("What route has the robot dog taken through the sessions?", "lab", "trajectory"),
    ("When was the car park at its fullest?", "parking", "busiest_session"),
    ("Which visit would have been the worst for finding a space?", "parking", "busiest_session"),
    ("Which visit offered the most free bays?", "parking", "quietest_session"),
    ("What's new or gone between S2 and S8?", "lab", "session_diff"),
    ("What all is being tracked in the lab?", "lab", "inventory"),
    ("When did the vacuum cleaner go out of sight?", "lab", "disappearance"),
    ("Which objects have stayed exactly where they started?", "lab", "stable_set"),
    ("Was the fridge in the lab continuously from session 2 until session 7?", "lab", "present_during"),
]


# A fourth batch, written when last_seen and missing_set were added (after their prototypes, before it was first
# run), every type: 45 of 48 on its first run. Two of the misses were router faults it showed and are fixed ("What's
# missing?" was taken for another language; "what's the last session the robot dog was seen in" named session 10);
# the third was a wording equal to a prototype, replaced. 48 of 48 since, so it is no longer unseen.
PARAPHRASES_4: list[tuple[str, str, str]] = [
    ("When did the white board show up?", "lab", "first_appearance"),
    ("Since when has the printer been around?", "lab", "first_appearance"),
    ("What happened with the scissors in session 4?", "lab", "event_at"),
    ("What did the brown basket do at S6?", "lab", "event_at"),
    ("Did the blue tote bag get moved in session 3?", "lab", "moved_at"),
    ("Was the green chair moved during the fifth session?", "lab", "moved_at"),
    ("Was the fridge in the room in session 2?", "lab", "present_at"),
    ("Could the robot see the white board at S7?", "lab", "present_at"),
    ("Did the scissors return in session 8?", "lab", "reappeared_at"),
    ("Was the robot dog back at S5?", "lab", "reappeared_at"),
    ("Did the white board stay where it was in session 6?", "lab", "stayed_at"),
    ("Did the fridge remain in place at S4?", "lab", "stayed_at"),
    ("Was the printer at the same spot in S2 and S8?", "lab", "same_location"),
    ("Compare the location of the brown basket in session 1 and session 5.", "lab", "same_location"),
    ("Is the fridge a good landmark?", "lab", "landmark"),
    ("Can the robot navigate using the white board?", "lab", "landmark"),
    ("How often has the blue tote bag been moved?", "lab", "move_count"),
    ("How many moves did the scissors make?", "lab", "move_count"),
    ("Which object was moved the most?", "lab", "most_moved"),
    ("What's the most frequently moved item?", "lab", "most_moved"),
    ("Which object never changes?", "lab", "most_stable"),
    ("What is the least moved object?", "lab", "most_stable"),
    ("When did the brown basket last move?", "lab", "last_move"),
    ("When was the scissors moved most recently?", "lab", "last_move"),
    ("Where's the printer?", "lab", "current_location"),
    ("Where can I find the fridge right now?", "lab", "current_location"),
    ("Where was the white board in session 3?", "lab", "current_location"),
    ("Show me where the blue tote bag has been over time.", "lab", "trajectory"),
    ("Give me the history of the robot dog's positions.", "lab", "trajectory"),
    ("Which session had the most objects?", "parking", "busiest_session"),
    ("Which session had the fewest objects?", "parking", "quietest_session"),
    ("What changed since session 5?", "lab", "session_diff"),
    ("What's different between S2 and S7?", "lab", "session_diff"),
    ("What objects are in the room?", "lab", "inventory"),
    ("How many things are in the room right now?", "lab", "inventory"),
    ("When did the scissors go missing?", "lab", "disappearance"),
    ("Has the fridge ever disappeared?", "lab", "disappearance"),
    ("Which objects have never moved?", "lab", "stable_set"),
    ("What stayed in the same place the whole time?", "lab", "stable_set"),
    ("Was the white board there the whole time from session 2 to session 6?", "lab", "present_during"),
    ("Was the printer present throughout sessions 3 to 7?", "lab", "present_during"),
    ("When was the fridge last observed?", "lab", "last_seen"),
    ("When did the robot last see the white board?", "lab", "last_seen"),
    ("What's the last session the robot dog was seen in?", "lab", "last_seen"),
    ("What's missing?", "lab", "missing_set"),
    ("Which objects have disappeared?", "lab", "missing_set"),
    ("What is gone now?", "lab", "missing_set"),
    ("Which objects are no longer here?", "lab", "missing_set"),
]


# A fifth batch, written after the router's superlative signs and class readings began and run once at the end of
# that change: 63 of 69 on its first run (the router before the change: 57 of 69).
PARAPHRASES_5: list[tuple[str, str, str]] = [
    ("What session did the blue tote bag make its first appearance in?", "lab", "first_appearance"),
    ("When was the white chair spotted for the first time ever?", "lab", "first_appearance"),
    ("Which session introduced the robot dog?", "lab", "first_appearance"),
    ("How did the scissors change in session 5?", "lab", "event_at"),
    ("What's the record for the white board in S7?", "lab", "event_at"),
    ("What change was noted for the brown basket during session 3?", "lab", "event_at"),
    ("Was the white board pushed to another location in S7?", "lab", "moved_at"),
    ("Did the green chair's position shift in session 4?", "lab", "moved_at"),
    ("Had someone moved the scissors by session 5?", "lab", "moved_at"),
    ("Did the robot observe the brown basket in session 2?", "lab", "present_at"),
    ("Was the fridge in view during S3?", "lab", "present_at"),
    ("Could the white chair be found in session 6?", "lab", "present_at"),
    ("Was session 8 when the scissors came back?", "lab", "reappeared_at"),
    ("Did the green chair make a comeback in S9?", "lab", "reappeared_at"),
    ("Had the scissors returned by the eighth session?", "lab", "reappeared_at"),
    ("Did the printer stay exactly where it was in session 7?", "lab", "stayed_at"),
    ("Was the white chair left in place during S4?", "lab", "stayed_at"),
    ("Had the fridge not budged in session 9?", "lab", "stayed_at"),
    ("Was the green chair in one and the same place in S2 and S3?", "lab", "same_location"),
    ("Did the white board sit at the same coordinates in session 1 and session 5?", "lab", "same_location"),
    ("Were the brown basket's positions in S1 and S6 identical?", "lab", "same_location"),
    ("Is the white board a trustworthy landmark?", "lab", "landmark"),
    ("Can the robot rely on the fridge when localizing?", "lab", "landmark"),
    ("Is the brown basket too mobile to be used as a reference?", "lab", "landmark"),
    ("How many relocations has the robot dog undergone?", "lab", "move_count"),
    ("How many times has the green chair been moved around?", "lab", "move_count"),
    ("What's the move count for the scissors?", "lab", "move_count"),
    ("Which thing is relocated most often?", "lab", "most_moved"),
    ("What object is the most restless?", "lab", "most_moved"),
    ("Which item has been moved the greatest number of times?", "lab", "most_moved"),
    ("Which item has been moved the fewest times?", "lab", "most_stable"),
    ("Which object is the least likely to have moved?", "lab", "most_stable"),
    ("What single object is the most immobile?", "lab", "most_stable"),
    ("What was the white board's latest relocation?", "lab", "last_move"),
    ("When was the robot dog moved for the final time?", "lab", "last_move"),
    ("In which session did the scissors last get moved?", "lab", "last_move"),
    ("What is the current position of the printer?", "lab", "current_location"),
    ("Where does the white chair stand now?", "lab", "current_location"),
    ("Where has the brown basket ended up?", "lab", "current_location"),
    ("Where was the white board during each visit?", "lab", "trajectory"),
    ("Show me all the places the green chair has been.", "lab", "trajectory"),
    ("Track the robot dog's position through the sessions.", "lab", "trajectory"),
    ("Which session saw the most parked vehicles?", "parking", "busiest_session"),
    ("When were the fewest parking spots available?", "parking", "busiest_session"),
    ("On which visit was the lot most packed?", "parking", "busiest_session"),
    ("Which visit had the fewest cars?", "parking", "quietest_session"),
    ("When was the lot least occupied?", "parking", "quietest_session"),
    ("When was the best chance of getting a parking spot?", "parking", "quietest_session"),
    ("How does session 3 compare to session 9?", "lab", "session_diff"),
    ("Tell me every change between S2 and S5.", "lab", "session_diff"),
    ("What moved, appeared or vanished from session 4 to session 8?", "lab", "session_diff"),
    ("What is in the lab at the moment?", "lab", "inventory"),
    ("Show me all the objects in memory.", "lab", "inventory"),
    ("Which things did the robot record in session 2?", "lab", "inventory"),
    ("At which session did the vacuum cleaner vanish?", "lab", "disappearance"),
    ("When did the scissors go missing?", "lab", "disappearance"),
    ("When was the green chair not found anymore?", "lab", "disappearance"),
    ("Which objects have never been relocated?", "lab", "stable_set"),
    ("What stayed in its place in every session?", "lab", "stable_set"),
    ("Name all the things that never changed location.", "lab", "stable_set"),
    ("Was the printer around the whole time from S2 to S9?", "lab", "present_during"),
    ("Was the white board present throughout sessions 4 to 8?", "lab", "present_during"),
    ("Did the fridge remain in the room between session 1 and session 10?", "lab", "present_during"),
    ("When was the blue tote bag seen most recently?", "lab", "last_seen"),
    ("What is the latest session with the vacuum cleaner in it?", "lab", "last_seen"),
    ("Until which session was the scissors observed?", "lab", "last_seen"),
    ("What is missing from the room now?", "lab", "missing_set"),
    ("Which objects have gone and not returned?", "lab", "missing_set"),
    ("What vanished and never came back?", "lab", "missing_set"),
]


# A sixth batch, written after the fifth's change had landed and run once: 68 of 69 on its first run (the router
# before the fifth's change: 65 of 69).
PARAPHRASES_6: list[tuple[str, str, str]] = [
    ("When did the fridge first get mapped?", "lab", "first_appearance"),
    ("First sighting of the scissors: which session?", "lab", "first_appearance"),
    ("Which run was the scissors' debut?", "lab", "first_appearance"),
    ("What event does the memory have for the robot dog at S9?", "lab", "event_at"),
    ("In the eighth session, what happened to the scissors?", "lab", "event_at"),
    ("Session 4: any event for the green chair?", "lab", "event_at"),
    ("Between session 5 and the one before, did the white board move?", "lab", "moved_at"),
    ("Did the vacuum cleaner get carried somewhere else in S8?", "lab", "moved_at"),
    ("Was the robot dog displaced at the sixth visit?", "lab", "moved_at"),
    ("Was the printer observed in session 6?", "lab", "present_at"),
    ("Did session 2 include the white chair?", "lab", "present_at"),
    ("Was the blue tote bag anywhere to be seen in S5?", "lab", "present_at"),
    ("Did the green chair return during session 9?", "lab", "reappeared_at"),
    ("Was S8 the session in which the scissors reappeared?", "lab", "reappeared_at"),
    ("Did the vacuum cleaner show up again at session 10?", "lab", "reappeared_at"),
    ("Did the white board stay where it was in session 8?", "lab", "stayed_at"),
    ("In S6 did the fridge remain in its spot?", "lab", "stayed_at"),
    ("Was the printer undisturbed in session 9?", "lab", "stayed_at"),
    ("Did the white chair occupy the same spot in S4 and S9?", "lab", "same_location"),
    ("Were the green chair's locations in session 1 and session 3 the same?", "lab", "same_location"),
    ("Same position for the robot dog in S6 and S8?", "lab", "same_location"),
    ("Is the printer good for localisation?", "lab", "landmark"),
    ("Could the robot navigate by the white board?", "lab", "landmark"),
    ("How dependable is the fridge as a reference point?", "lab", "landmark"),
    ("Number of times the brown basket was moved?", "lab", "move_count"),
    ("How frequently has the white board been repositioned?", "lab", "move_count"),
    ("In total, how many moves did the scissors make?", "lab", "move_count"),
    ("Which object has the most moves?", "lab", "most_moved"),
    ("What gets moved the most in the lab?", "lab", "most_moved"),
    ("What is the most volatile item?", "lab", "most_moved"),
    ("Which object has moved the least?", "lab", "most_stable"),
    ("What's the most static object?", "lab", "most_stable"),
    ("Which object almost never changes place?", "lab", "most_stable"),
    ("When was the most recent relocation of the robot dog?", "lab", "last_move"),
    ("What was the last session in which the white board got moved?", "lab", "last_move"),
    ("Last time the brown basket moved?", "lab", "last_move"),
    ("Where is the vacuum cleaner right now?", "lab", "current_location"),
    ("Current location of the scissors?", "lab", "current_location"),
    ("Where can the green chair be found at present?", "lab", "current_location"),
    ("Where has the scissors been over time?", "lab", "trajectory"),
    ("Give me the location of the white board in every session.", "lab", "trajectory"),
    ("Describe the path the brown basket took across the visits.", "lab", "trajectory"),
    ("When were the most cars in the lot?", "parking", "busiest_session"),
    ("Which visit had the fewest empty bays?", "parking", "busiest_session"),
    ("When was parking hardest?", "parking", "busiest_session"),
    ("When was the lot emptiest?", "parking", "quietest_session"),
    ("Which session had the fewest vehicles?", "parking", "quietest_session"),
    ("When was it easiest to find a free bay?", "parking", "quietest_session"),
    ("What are the differences between S1 and S6?", "lab", "session_diff"),
    ("What changed from session 7 to session 10?", "lab", "session_diff"),
    ("List what moved, appeared or disappeared between session 2 and session 3.", "lab", "session_diff"),
    ("What objects are in the lab right now?", "lab", "inventory"),
    ("Which items were there in session 4?", "lab", "inventory"),
    ("List the contents of the room.", "lab", "inventory"),
    ("When did the green chair vanish?", "lab", "disappearance"),
    ("In which session did the scissors go away?", "lab", "disappearance"),
    ("When was the vacuum cleaner last missing?", "lab", "disappearance"),
    ("Which objects have never moved?", "lab", "stable_set"),
    ("What has stayed in the same place all along?", "lab", "stable_set"),
    ("List every object that was never relocated.", "lab", "stable_set"),
    ("Was the white chair present from session 2 until session 8?", "lab", "present_during"),
    ("Was the fridge in the room throughout S1 to S10?", "lab", "present_during"),
    ("Did the printer stay present between session 3 and session 7?", "lab", "present_during"),
    ("When did the robot last see the scissors?", "lab", "last_seen"),
    ("What is the last session that includes the green chair?", "lab", "last_seen"),
    ("Most recent sighting of the blue tote bag?", "lab", "last_seen"),
    ("What is gone from the lab?", "lab", "missing_set"),
    ("Which objects are no longer around?", "lab", "missing_set"),
    ("Tell me which things disappeared without coming back.", "lab", "missing_set"),
]


@pytest.fixture(scope="module")
def store() -> Iterator[SqliteStore]:
    with SqliteStore(shared_scripted_memory(with_parking=True), read_only=True) as s:
        yield s


@pytest.fixture(scope="module")
def memory(store: SqliteStore) -> Memory:
    return Memory(store)


@pytest.fixture(scope="module")
def ids(store: SqliteStore) -> dict[str, str]:
    return track_ids(store, "lab")


@pytest.mark.parametrize(("question", "env", "qtype", "answer"), TAXONOMY, ids=[t[2] for t in TAXONOMY])
def test_taxonomy_forms_get_exact_typed_answers(
    memory: Memory, ids: dict[str, str], question: str, env: str, qtype: str, answer: dict[str, Any]
) -> None:
    if qtype in ("most_moved", "most_stable"):
        ties = [{"object": label, "track_id": ids[label]} for label in answer["ties"]]
        answer = {"object": answer["object"], "track_id": ids[answer["object"]], "count": answer["count"], "ties": ties}
    result = ask(memory, question, environment=env)
    assert (result.type, result.answer) == (qtype, answer)
    jsonschema.validate(result.document(), ask_json_schema())
    assert result.text and result.tool_calls and result.tokens.prompt == 0


def _routed_wrong(memory: Memory, batch: list[tuple[str, str, str]]) -> list[tuple[str, str, str]]:
    """(question, expected type, routed type) for every question of the batch routed elsewhere."""
    routed = [(q, t, ask(memory, q, environment=e).type) for q, e, t in batch]
    return [r for r in routed if r[1] != r[2]]


BATCHES = [
    ("paraphrase_accuracy", PARAPHRASES, 2),  # at least 30 of 32 unseen wordings
    ("paraphrase_2_accuracy", PARAPHRASES_2, 2),  # at least 14 of 16
    ("paraphrase_3_accuracy", PARAPHRASES_3, 2),  # at least 20 of 22
    ("paraphrase_4_accuracy", PARAPHRASES_4, 4),  # at least 44 of 48
    ("paraphrase_5_accuracy", PARAPHRASES_5, 7),  # at least 62 of 69
    ("paraphrase_6_accuracy", PARAPHRASES_6, 4),  # at least 65 of 69
]
"""(the accuracy's name in the test report, the batch, how many of it may route elsewhere)."""


@pytest.mark.parametrize(("name", "batch", "most_wrong"), BATCHES, ids=[b[0] for b in BATCHES])
def test_reworded_questions_route_to_the_same_types(
    memory: Memory,
    record_property: Callable[[str, object], None],
    name: str,
    batch: list[tuple[str, str, str]],
    most_wrong: int,
) -> None:
    wrong = _routed_wrong(memory, batch)
    record_property(name, f"{len(batch) - len(wrong)}/{len(batch)}")
    assert len(wrong) <= most_wrong, wrong


@pytest.mark.parametrize(
    ("question", "qtype"),
    [
        ("When did the robot last observe the white board?", "last_seen"),
        ("When was the printer most recently sighted?", "last_seen"),
        ("What has left the lab for good?", "missing_set"),
        ("Which objects never came back?", "missing_set"),
        ("What appeared in session 2?", "session_diff"),
        ("Did anything appear in session 3?", "session_diff"),
        ("List everything that moved in session 6.", "session_diff"),
        ("Did the scissors appear in session 2?", "event_at"),
    ],
)
def test_questions_asked_by_their_verb_route_by_its_cues(memory: Memory, question: str, qtype: str) -> None:
    # Without their cues "last" alone reads as the last move, "left for good" as an inventory of what is left,
    # "appeared" and "everything" in a session as what was present then, and an object's "appear in" as a move.
    assert ask(memory, question, environment="lab").type == qtype


def test_session_references_in_their_usual_forms() -> None:
    assert session_refs("in S1 and S10", 10) == [1, 10]
    assert session_refs("at Session 6", 10) == [6]
    assert session_refs("between sessions 3 and 5", 10) == [3, 5]
    assert session_refs("in the ninth session", 10) == [9]
    assert session_refs("in the last session", 12) == [12]
    # "the first session that ..." asks which session; it names none
    assert session_refs("What was the first session that included the printer?", 10) == []
    assert session_refs("the last session in which the sofa moved", 10) == []
    assert session_refs("What's the last session the sofa was seen in?", 10) == []
    assert session_refs("Which was the first session the sofa was in?", 10) == []
    assert session_refs("Was the sofa there in the last session?", 10) == [10]
    assert session_refs("across all sessions", 10) == []
    # two ordinals sharing one noun, and the elided end of a range
    assert session_refs("What changed between the first and the last session?", 10) == [1, 10]
    assert session_refs("Compare the second and fifth visits.", 10) == [2, 5]
    assert session_refs("What changed from the first session to the last?", 10) == [1, 10]
    assert session_refs("Was the sofa moved to the last spot?", 10) == []  # no session named before it
    assert session_refs("What was here on the newest visit?", 10) == [10]
    assert session_refs("in the most recent recording", 10) == [10]


def test_a_visit_or_run_is_a_session_only_as_a_noun() -> None:
    from ltmem.tools.router import session_words

    assert session_words("Where was the sofa during each visit?") == "Where was the sofa during each session?"
    assert session_words("At which runs was it full?") == "At which sessions was it full?"
    assert session_words("When should I visit to find a space?") == "When should I visit to find a space?"


def test_how_many_counts_a_label_unless_it_counts_events(memory: Memory) -> None:
    chairs = ask(memory, "How many chairs are in the lab now?", environment="lab")
    assert chairs.type == "inventory" and chairs.answer["label"] == "chair" and chairs.answer["count"] == 2
    assert ask(memory, "How many objects are in the lab now?", environment="lab").answer["label"] is None
    assert ask(memory, "How many times did the robot dog move?", environment="lab").type == "move_count"
    assert ask(memory, "How many chairs moved in session 5?", environment="lab").type != "inventory"


LAB_L = ["brown basket", "green chair", "plant with white pot", "printer", "robot dog", "scissor", "silver headphone"]
"""Labels of the authors' Lab-L (its sofa, vacuum and white board left out)."""


@pytest.mark.parametrize(
    ("question", "named"),
    [
        ("Where is the plant?", "plant with white pot"),  # the head phrase before "with"
        ("Where is the dog?", "robot dog"),  # a more specific form
        ("Where is the basket now?", "brown basket"),
        ("Where is the white chair now?", None),  # the green chair is not white
        ("Where is the red basket?", None),
    ],
)
def test_a_phrase_names_a_label_by_its_words_and_never_across_a_colour(question: str, named: str | None) -> None:
    from ltmem.tools.embedding import get_embedder
    from ltmem.tools.router import route

    assert route(question, LAB_L, 10, get_embedder()).object == named


def test_nouns_of_one_colour_must_be_synonyms_for_a_phrase_to_name_a_label() -> None:
    from ltmem.tools.embedding import get_embedder
    from ltmem.tools.router import route

    labels = [*LAB_L, "white board", "white desk"]  # chair / desk: 0.60 once "white" is set aside
    assert route("Where is the white chair now?", labels, 10, get_embedder()).object is None
    assert route("Where is the white desk?", labels, 10, get_embedder()).object == "white desk"


def test_the_robot_alone_is_the_observer_and_sessions_are_counted_not_labels() -> None:
    from ltmem.tools.embedding import get_embedder
    from ltmem.tools.router import route

    for question in ("How many sessions has the robot recorded?", "How many times has the robot visited the lab?"):
        routed = route(question, LAB_L, 10, get_embedder())
        assert (routed.type, routed.object, routed.unknown_object) == ("sessions", None, None), question
    assert route("How many recordings does the memory hold?", LAB_L, 10, get_embedder()).unknown_object is None
    assert route("Where is the robot dog?", LAB_L, 10, get_embedder()).object == "robot dog"


def test_contractions_are_english() -> None:
    assert unsupported("What's missing?") is None and unsupported("Where's the sofa?") is None
    assert unsupported("Wo ist der Stuhl?") is not None and unsupported("Où est la chaise ?") is not None


def test_the_environment_is_inferred_from_the_object_or_required(memory: Memory) -> None:
    assert ask(memory, "Where is the fridge now?").answer == {"position": [9.0, 9.0, 0.9], "as_of_session": 10}
    with pytest.raises(AmbiguousError, match="--environment"):
        ask(memory, "Which object is the most stable?")


def test_unknown_objects_and_sessions_are_clear_errors(memory: Memory) -> None:
    with pytest.raises(NotFoundError, match="known labels: robot dog"):
        ask(memory, "When did the spaceship first appear?", environment="lab")
    with pytest.raises(NotFoundError, match="session 12"):
        ask(memory, "Did the fridge move at session 12?", environment="lab")


def test_a_description_that_fits_two_objects_is_answered_for_each(memory: Memory, ids: dict[str, str]) -> None:
    result = ask(memory, "Where is the chair now?", environment="lab")
    assert result.type == "current_location" and result.answer is None  # the two answers differ
    assert result.candidates is not None
    got = {c["track_id"]: (c["label"], c["answer"]) for c in result.candidates}
    assert got == {
        ids["green chair"]: ("green chair", {"position": [2.95, 0.89, 0.25], "as_of_session": 10}),
        ids["white chair"]: ("white chair", {"position": [6.0, 6.0, 0.0], "as_of_session": 10}),
    }
    assert ids["green chair"] in result.text and ids["white chair"] in result.text


# -- a real memory: simulated scenes, ingested, asked their own ground-truth questions -------------------


@pytest.fixture(scope="module")
def simulated() -> Iterator[list[tuple[Memory, dict[str, Any]]]]:
    from support.memories import shared_memory

    out, stores = [], []
    for seed, scene in ((7, "lab"), (3, "parking")):
        mem, truth = shared_memory(seed=seed, scene=scene)
        stores.append(SqliteStore(mem, read_only=True))
        out.append((Memory(stores[-1]), truth))
    yield out
    for s in stores:
        s.close()


def test_ground_truth_questions_on_simulated_memories(
    simulated: list[tuple[Memory, dict[str, Any]]], record_property: Callable[[str, object], None]
) -> None:
    """Scored as `ltmem eval` scores them (`evals.metrics.answer_correct`: positions within 0.3 m, Euclidean),
    and routed to the question's own type."""
    total = right = 0
    misses = []
    for memory, truth in simulated:
        for item in truth["qa"]:
            total += 1
            try:
                result = ask(memory, item["question"])
            except LtMemError as exc:
                misses.append((item["question"], str(exc)))
                continue
            if result.type == item["type"] and metrics.answer_correct(metrics.scored_answer(result), item):
                right += 1
            else:
                misses.append((item["question"], result.type, result.answer))
    record_property("ground_truth_accuracy", f"{right}/{total}")
    assert total >= 40
    # 52 of 59 on the router-independent wordings when they were introduced (lab seed 7 and parking seed 3); the
    # questions about new types, shared labels, ties and held sessions came later (60 of 74 then; 70 since "the first
    # session that included it" no longer names session 1 and prototypes were added for the types missed most; 73 of
    # 78 with last_seen and missing_set, of whose four questions one is missed)
    assert right / total >= 0.8, misses


def test_cli_json_output_has_exactly_the_documented_fields(capsys: pytest.CaptureFixture[str]) -> None:
    from support.memories import shared_memory

    from ltmem.cli import main

    mem, truth = shared_memory(seed=7)
    item = next(i for i in truth["qa"] if i["type"] == "first_appearance")
    assert main(["ask", "--memory", str(mem), "--json", item["question"]]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == ["question", "type", "answer", "text", "tool_calls", "tokens"]
    assert doc["type"] == "first_appearance" and doc["answer"] == item["answer"]
    assert all(set(c) == {"name", "args"} for c in doc["tool_calls"])
    # the tool-output tokens are those of the calls' results as an agent gets them from the tools
    with SqliteStore(mem, read_only=True) as store:
        memory = Memory(store)
        results = [registry.compact_json(registry.get(c["name"]).run(memory, c["args"])) for c in doc["tool_calls"]]
    assert doc["tokens"] == {"prompt": 0, "completion": 0, "tool_output": sum(map(count_tokens, results))}
    assert doc["tokens"]["tool_output"] > 0
    assert main(["ask", "--memory", str(mem), "--json", "--environment", "attic", "Q?"]) == 1
    out = capsys.readouterr()
    assert json.loads(out.out)["answer"] is None and "attic" in out.err
    assert main(["ask", "--memory", str(mem), item["question"]]) == 0
    assert capsys.readouterr().out.strip().endswith(f"Session {item['answer']['session']}.")


# -- the LLM agent loop against a scripted OpenAI-compatible server ------------------------------------------


@pytest.fixture
def stub() -> Iterator[ScriptedEndpoint]:
    with ScriptedEndpoint() as s:
        yield s


def _client(stub: ScriptedEndpoint) -> LlmClient:
    return LlmClient(LlmConfig(base_url=stub.base_url, model="stub", timeout_s=5))


def test_agent_loop_routes_with_tools_and_the_memory_computes_the_answer(
    memory: Memory, ids: dict[str, str], stub: ScriptedEndpoint
) -> None:
    dog = ids["robot dog"]
    stub.push(
        Reply.call("find_objects", {"query": "robotic dog"}, prompt_tokens=700, completion_tokens=20),
        Reply.call("answer_query", {"type": "event_at", "object": dog, "sessions": [6]}, prompt_tokens=900),
    )
    result = ask(
        memory, "What happened to the robot dog at Session 6?", environment="lab", llm="openai", client=_client(stub)
    )
    assert result.type == "event_at"
    assert result.answer == {"session": 6, "event": "MOVE", "from": [0.0, 0.0, 0.0], "to": [2.0, 1.0, 0.0]}
    assert (result.tokens.prompt, result.tokens.completion) == (1600, 30)
    assert result.tool_calls[0].name == "find_objects"
    first, second = stub.requests
    assert {t["function"]["name"] for t in first["tools"]} >= {"get_live", "answer_query"}
    tool_msg = second["messages"][-1]
    assert tool_msg["role"] == "tool" and json.loads(tool_msg["content"])["candidates"][0]["track_id"] == dog


def test_agent_loop_recovers_from_bad_arguments_and_fails_clearly(memory: Memory, stub: ScriptedEndpoint) -> None:
    stub.push(
        Reply.call("get_live", "{broken json"),
        Reply.call("answer_query", {"type": "nonsense", "object": None, "sessions": []}),
        Reply.call("answer_query", {"type": "move_count", "object": "robot dog", "sessions": []}),
    )
    result = ask(memory, "How often did the robot dog move?", environment="lab", llm="openai", client=_client(stub))
    assert result.answer == {"count": 2}
    assert stub.requests[1]["messages"][-1]["content"].startswith("error: arguments are not a JSON object")
    stub.push(Reply(hang=True), Reply.call("answer_query", {"type": "move_count", "object": "robot dog"}))
    client = LlmClient(LlmConfig(base_url=stub.base_url, timeout_s=0.5))
    retried = ask(memory, "How often did the robot dog move?", environment="lab", llm="openai", client=client)
    assert retried.answer == {"count": 2}
    stub.push(Reply(status=500), Reply(raw=b"x" * 2_000_000))
    with pytest.raises(LtMemError, match="LLM endpoint failed: response larger than"):
        ask(memory, "How often did the robot dog move?", environment="lab", llm="openai", client=_client(stub))
    stub.push(Reply(content="It moved twice."), Reply(content="Twice, really."))
    with pytest.raises(LtMemError, match="without calling answer_query"):
        ask(memory, "How often did the robot dog move?", environment="lab", llm="openai", client=_client(stub))


def test_the_papers_facts_through_ask_on_the_authors_lab_l_memory(demo_data: Path, tmp_path: Path) -> None:
    from ltmem.commands.shipped import Ingestor
    from ltmem.evals.ltmem_demo import write_sessions
    from ltmem.ingestion.ingestor import load_all
    from ltmem.store.vectors import ChromaIndex

    paths = write_sessions("lab-l", tmp_path / "sessions", demo_data)
    mem = tmp_path / "mem"
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths))
    with SqliteStore(mem, read_only=True) as store:
        memory = Memory(store)
        assert ask(memory, "When did the scissors first appear?").answer == {"session": 3}
        assert ask(memory, "Which object moved most frequently?").answer["object"] == "brown basket"  # type: ignore[index]
        assert ask(memory, "Can I use the printer as a navigation landmark?").answer == {"value": True}


def test_cli_llm_openai_reads_the_endpoint_from_the_environment(
    stub: ScriptedEndpoint, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from support.memories import shared_memory

    from ltmem.cli import main

    mem, truth = shared_memory(seed=7)
    item = next(i for i in truth["qa"] if i["type"] == "move_count")
    obj = max((o["label"] for o in truth["objects"] if o["label"] in item["question"]), key=len)
    monkeypatch.setenv("LTMEM_LLM_BASE_URL", stub.base_url)
    monkeypatch.setenv("LTMEM_LLM_MODEL", "scripted")
    stub.push(
        Reply.call("answer_query", {"type": "move_count", "object": obj}, prompt_tokens=1100, completion_tokens=25)
    )
    assert main(["ask", "--memory", str(mem), "--json", "--llm", "openai", item["question"]]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["type"] == "move_count" and doc["answer"] == item["answer"]
    assert (doc["tokens"]["prompt"], doc["tokens"]["completion"]) == (1100, 25) and doc["tokens"]["tool_output"] > 0
    assert stub.requests[0]["model"] == "scripted"


def test_the_agent_can_decline_and_an_attribute_question_never_reaches_the_llm(
    memory: Memory, stub: ScriptedEndpoint
) -> None:
    stub.push(Reply.call("cannot_answer", {"reason": "the memory records where things are, not who uses them"}))
    result = ask(memory, "Who uses the robot dog on weekends?", environment="lab", llm="openai", client=_client(stub))
    assert result.type == "unsupported" and result.answer["kind"] == "not_understood"  # type: ignore[index]
    assert result.text == "cannot answer from memory: the memory records where things are, not who uses them"
    assert "cannot_answer" in {t["function"]["name"] for t in stub.requests[0]["tools"]}
    asked = len(stub.requests)
    colour = ask(memory, "What colour is the robot dog?", environment="lab", llm="openai", client=_client(stub))
    assert colour.type == "unsupported" and colour.answer["kind"] == "attribute"  # type: ignore[index]
    assert len(stub.requests) == asked  # refused before any LLM call
    # another language is the router's limit, not the agent's: the question goes to the LLM
    stub.push(Reply.call("answer_query", {"type": "move_count", "object": "robot dog"}))
    spanish = "¿Cuántas veces se movió el perro robot?"
    other = ask(memory, spanish, environment="lab", llm="openai", client=_client(stub))
    assert other.type == "move_count" and other.answer == {"count": 2}
