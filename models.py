"""Typed models, in one place: session input, memory records, and the shapes tools return.

Units and frames are in the names where the format allows (`displacement_m`); positions are
metres in the environment's global frame. Closed vocabularies are enums.
"""

from __future__ import annotations

from enum import StrEnum
from functools import cache
from typing import Annotated, Any, Generic, Literal, TypeVar, Union, get_args

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    GetJsonSchemaHandler,
    SerializerFunctionWrapHandler,
    TypeAdapter,
    create_model,
    model_serializer,
)
from pydantic.json_schema import JsonSchemaValue

Vec3 = tuple[float, float, float]


class EventType(StrEnum):
    APPEAR = "APPEAR"
    DISAPPEAR = "DISAPPEAR"
    MOVE = "MOVE"
    NONE = "NONE"
    REAPPEAR = "REAPPEAR"
    ALIGNMENT_FAILURE = "ALIGNMENT_FAILURE"

    @classmethod
    def _missing_(cls, value: object) -> EventType | None:
        # Accept the paper's spellings on input: "RE-APPEAR", "re-appear", "Move", "alignment failure".
        if isinstance(value, str):
            key = value.strip().upper().replace("-", "").replace(" ", "_")
            key = "REAPPEAR" if key == "REAPPEAR" else key
            for member in cls:
                if member.value.replace("_", "") == key.replace("_", ""):
                    return member
        return None


STATE_CHANGES = (EventType.APPEAR, EventType.DISAPPEAR, EventType.MOVE, EventType.REAPPEAR)
"""The event types that Event F1 scores (NONE and alignment failures are left out)."""


class Status(StrEnum):
    PRESENT = "present"
    ABSENT = "absent"
    UNOBSERVED = "unobserved"
    """Not seen, but its last known place lay outside the session's coverage."""
    HELD = "held"
    """Seen, but the update was held (ambiguous identity or a pending decision)."""


class Decision(StrEnum):
    """The re-identification verdict for one observation."""

    MATCH = "MATCH"
    NEW_TRACK = "NEW_TRACK"
    HOLD = "HOLD"


class IntegrityStatus(StrEnum):
    """The structural integrity check's outcome for one session."""

    VERIFIED = "verified"
    """Enough anchors agree with Live memory's frame."""
    HELD = "held"
    """The anchors agree on a frame error: the session changed nothing but its alignment-failure event."""
    UNVERIFIABLE = "unverifiable"
    """Too few anchors to judge (the first session, a scene of volatile objects): processed as it is."""
    REALIGNED = "realigned"
    """Held, then corrected by the estimated frame error and processed (`ingest --realign`)."""


class Action(StrEnum):
    """The update policy's choice for one track in one session."""

    HOLD = "HOLD"
    OVERWRITE = "OVERWRITE"
    MULTI_HYPOTHESIS = "MULTI_HYPOTHESIS"


QueryType = Literal[
    "first_appearance",
    "event_at",
    "moved_at",
    "present_at",
    "reappeared_at",
    "stayed_at",
    "same_location",
    "landmark",
    "move_count",
    "most_moved",
    "most_stable",
    "last_move",
    "current_location",
    "trajectory",
    "busiest_session",
    "quietest_session",
]
"""The query types of `ltmem ask` and the simulator's QA (the paper's taxonomy), one answer schema each."""
QUERY_TYPES: tuple[str, ...] = get_args(QueryType)


class Stability(StrEnum):
    STATIC = "static"
    SEMI_STATIC = "semi-static"
    VOLATILE = "volatile"


# ---------------------------------------------------------------------------------------------
# Session observation format ltmem.session/v1 (validated by schemas/session.v1.json first)
# ---------------------------------------------------------------------------------------------

SESSION_SCHEMA = "ltmem.session/v1"


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Observation(_Frozen):
    id: str
    label: str
    centroid: Vec3
    volume: float | None = None
    extent: Vec3 | None = None
    embedding: tuple[float, ...] | None = None
    image: str | None = None
    confidence: float | None = None
    frames: int | None = None


class SessionInfo(_Frozen):
    index: int = Field(ge=1)
    id: str | None = None
    recorded_at: str | None = None
    metadata: dict[str, Any] = Field(default_factory=dict)


class Coverage(_Frozen):
    boxes: tuple[tuple[float, float, float, float, float, float], ...] = ()


class SessionFile(_Frozen):
    """One environment observed once: the contract between perception and reasoning."""

    model_config = ConfigDict(frozen=True, extra="allow", populate_by_name=True)

    schema_: str = Field(alias="schema", default=SESSION_SCHEMA)
    environment: str
    session: SessionInfo
    coverage: Coverage | None = None
    observations: tuple[Observation, ...]

    @property
    def index(self) -> int:
        return self.session.index

    @property
    def session_id(self) -> str:
        return self.session.id or f"S{self.session.index}"


# ---------------------------------------------------------------------------------------------
# Memory records (what the store persists and exports)
# ---------------------------------------------------------------------------------------------


class Hypothesis(BaseModel):
    position: Vec3
    confidence: float
    first_session: int
    last_support_session: int
    weight: float = 1.0
    lead_sessions: int = 0
    """Consecutive sessions in which this hypothesis beat every other by the promotion margin."""


class Event(BaseModel):
    id: int | None = None
    """Position in the Delta log (assigned by the store; increases with every appended event)."""
    environment: str
    session: int
    track_id: str | None
    type: EventType
    observation_id: str | None = None
    position: Vec3 | None = None
    previous_position: Vec3 | None = None
    displacement_m: float | None = None
    decided_session: int | None = None
    """The session whose evidence settled this event (later than `session` for a promoted hypothesis)."""
    details: dict[str, Any] = Field(default_factory=dict)


class SessionRecord(BaseModel):
    environment: str
    index: int
    id: str
    recorded_at: str | None = None
    metadata: dict[str, Any] = Field(default_factory=dict)
    held: bool = False
    anchor_displacement_m: float | None = None
    anchors: int = 0
    integrity: dict[str, Any] | None = None
    """The integrity check's outcome: `status` (an IntegrityStatus), `anchors`, and where measured `residual_m`,
    `shift_m`, `yaw_deg`, `translation_m` (held or realigned), `reason`. None in memories made before it."""
    observations: int = 0
    matches: int = 0
    new_tracks: int = 0
    holds: int = 0
    judge_calls: int = 0
    tokens_prompt: int = 0
    tokens_completion: int = 0
    digest: str | None = None
    """SHA-256 of the session document's canonical content (what `ingest --replace` changes)."""


class ObservationRecord(BaseModel):
    """One observation as the memory keeps it: where it went and why."""

    environment: str
    session: int
    observation_id: str
    label: str
    centroid: Vec3
    track_id: str | None
    decision: Decision
    score: float | None = None
    evidence: dict[str, Any] = Field(default_factory=dict)
    volume: float | None = None
    confidence: float | None = None


# ---------------------------------------------------------------------------------------------
# Export format ltmem.export/v1
# ---------------------------------------------------------------------------------------------

EXPORT_SCHEMA = "ltmem.export/v1"


class ExportSession(BaseModel):
    environment: str
    index: int
    id: str
    recorded_at: str | None
    held: bool
    integrity: dict[str, Any] | None = None


class ExportTrackState(BaseModel):
    """An exported track's state at the memory's last session (the export's shape; the engine's working state is
    ltmem.memory.state.TrackState, the stored row ltmem.store.readers.StoredTrack)."""

    status: Status
    position: Vec3 | None
    last_seen_session: int | None
    hypotheses: list[Hypothesis] = Field(default_factory=list)


class ExportTrack(BaseModel):
    environment: str
    track_id: str
    label: str
    label_variants: list[str] = Field(default_factory=list)
    """Other labels its observations carried (label-compatible variants), in order of first sight."""
    observation_ids: list[str]
    volatility: float
    move_count: int
    change_count: int
    state: ExportTrackState


class ExportEvent(BaseModel):
    environment: str
    track_id: str | None
    session: int
    type: EventType
    observation_id: str | None
    position: Vec3 | None
    previous_position: Vec3 | None
    displacement_m: float | None


class Export(BaseModel):
    schema_: str = Field(alias="schema", default=EXPORT_SCHEMA)
    sessions: list[ExportSession]
    tracks: list[ExportTrack]
    events: list[ExportEvent]
    calibration: list[dict[str, Any]] = Field(default_factory=list)
    """Per environment: what the memory learned about its appearance evidence (ltmem.memory.calibration)."""
    configs: list[dict[str, Any]] = Field(default_factory=list)
    """Per environment: the reasoning-layer configuration its last ingest ran with (ltmem.config.Config), which
    the query side answers with; null for a memory written before ltmem recorded it."""

    model_config = ConfigDict(populate_by_name=True)


# ==== Tool results (query side) ====
# The shapes the query tools return; the same models are the MCP tools' output schemas.
# Positions are metres in the environment's global frame, rounded to the centimetre. Optional
# fields are left out of a response when empty (token-lean), so every optional field has a default.

Position = list[float]
"""[x, y, z] metres, world frame, rounded to 0.01 m."""


class _ToolModel(BaseModel):
    model_config = ConfigDict(extra="forbid")


class HypothesisView(_ToolModel):
    position: Position
    confidence: float


class ObjectState(_ToolModel):
    track_id: str
    label: str
    status: Status
    position: Position | None = None
    """Best estimate (the highest-confidence hypothesis); absent when never placed."""
    hypotheses: list[HypothesisView] | None = None
    """Competing locations, only while the track is multi-hypothesis."""
    last_seen_session: int | None = None
    volatility: float
    stability: Stability
    move_count: int | None = None
    change_count: int | None = None


class LiveResult(_ToolModel):
    environment: str
    as_of_session: int
    objects: list[ObjectState]
    next_cursor: str | None = None
    """Pass as `cursor` for the next page of objects; absent on the last page."""


class EventView(_ToolModel):
    id: int
    """Position in the Delta log; cursors page by it."""
    session: int
    type: EventType
    track_id: str | None = None
    label: str | None = None
    position: Position | None = None
    previous_position: Position | None = None
    displacement_m: float | None = None


class EventPage(_ToolModel):
    environment: str
    track_id: str | None = None
    """The object of a page filtered by `object` (its events then leave out `track_id` and `label`)."""
    label: str | None = None
    events: list[EventView]
    next_cursor: str | None = None
    """Pass as `cursor` to get the next page; absent on the last page."""


class TrajectoryPoint(_ToolModel):
    session: int
    present: bool
    position: Position | None = None
    event: EventType | None = None
    """This track's event in that session; absent when the memory recorded none."""


class TrajectoryResult(_ToolModel):
    environment: str
    track_id: str
    label: str
    points: list[TrajectoryPoint]
    total: int
    """Points in all (one per session)."""
    next_cursor: str | None = None
    """Pass as `cursor` for the next page; absent on the last page."""


class VolatilityEntry(_ToolModel):
    track_id: str
    label: str
    volatility: float
    move_count: int
    change_count: int
    stability: Stability
    first_session: int | None = None
    """The session the track appeared in (its first APPEAR)."""


class VolatilityRank(_ToolModel):
    environment: str
    by: str
    order: str
    tracks: list[VolatilityEntry]


class SessionState(_ToolModel):
    session: int
    present: bool
    position: Position | None = None


class SessionComparison(_ToolModel):
    environment: str
    track_id: str
    label: str
    session_a: SessionState
    session_b: SessionState
    same_location: bool
    distance_m: float | None = None
    """Distance between the two positions; absent when the object was missing in either session."""
    tolerance_m: float
    """The track's volatility-conditioned motion tolerance: farther apart than this counts as moved."""


class ObjectCandidate(_ToolModel):
    track_id: str
    label: str
    score: float
    status: Status
    position: Position | None = None


class FindResult(_ToolModel):
    environment: str
    query: str
    candidates: list[ObjectCandidate]


class IntegrityView(_ToolModel):
    """The structural integrity check's outcome for a session (see `IntegrityStatus`)."""

    status: IntegrityStatus
    anchors: int
    """Anchors that agreed with the fitted frame."""
    residual_m: float | None = None
    shift_m: float | None = None
    """Estimated frame error: shift of the anchors' centroid (held or realigned sessions)."""
    yaw_deg: float | None = None

    @classmethod
    def of(cls, details: dict[str, Any] | None) -> IntegrityView | None:
        if not details:
            return None
        moved = details.get("status") in ("held", "realigned")
        return cls(
            status=IntegrityStatus(details["status"]),
            anchors=int(details.get("anchors", 0)),
            residual_m=details.get("residual_m"),
            shift_m=details.get("shift_m") if moved else None,
            yaw_deg=details.get("yaw_deg") if moved else None,
        )


class SessionCounts(_ToolModel):
    session: int
    id: str
    recorded_at: str | None = None
    metadata: dict[str, Any] | None = None
    held: bool = False
    integrity: IntegrityView | None = None
    total: int
    """Observations counted (of `label` when given, else of every label)."""
    counts: dict[str, int]


class SessionStats(_ToolModel):
    environment: str
    label: str | None = None
    sessions: list[SessionCounts]
    busiest_session: int | None = None
    busiest_ties: list[int] | None = None
    """Other sessions as busy as `busiest_session`."""
    quietest_session: int | None = None
    quietest_ties: list[int] | None = None
    total_sessions: int
    next_cursor: str | None = None
    """Pass as `cursor` for the next page of sessions; absent on the last page."""


class SessionView(_ToolModel):
    index: int
    id: str
    recorded_at: str | None = None
    metadata: dict[str, Any] | None = None
    held: bool = False
    integrity: IntegrityView | None = None
    observations: int


class SessionList(_ToolModel):
    environment: str
    sessions: list[SessionView]
    total: int
    next_cursor: str | None = None
    """Pass as `cursor` for the next page; absent on the last page."""


class MemorySummary(_ToolModel):
    environment: str
    environments: list[str]
    """Every environment in the memory (pass one as `environment` to other tools)."""
    sessions: int
    first_session: int | None = None
    last_session: int | None = None
    held_sessions: list[int] | None = None
    tracks: int
    status_counts: dict[str, int]
    event_counts: dict[str, int]
    labels: dict[str, int]
    """Tracks per label."""
    most_volatile: list[VolatilityEntry]
    most_stable: list[VolatilityEntry]


# ---------------------------------------------------------------------------------------------
# Typed answers (`answer_query`, `ltmem ask`): one model per query type, a discriminated union on `type`
# ---------------------------------------------------------------------------------------------

AskType = Literal[
    QueryType,
    "session_diff",
    "inventory",
    "disappearance",
    "stable_set",
    "present_during",
    "last_seen",
    "missing_set",
    "sessions",
]
"""The types `ltmem ask` and `answer_query` answer: the paper's taxonomy plus the questions people also ask."""
ASK_TYPES: tuple[str, ...] = get_args(AskType)


class _Body(_ToolModel):
    """An answer body: its nulls mean "never" or "absent", so they survive the token-lean `exclude_none` dump,
    and its fields keep their declared order and JSON names (`from`)."""

    model_config = ConfigDict(extra="forbid", serialize_by_alias=True, validate_by_name=True)

    @model_serializer(mode="wrap")
    def _keep_nulls(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        data = handler(self)
        return {(f.alias or name): data.get(f.alias or name) for name, f in type(self).model_fields.items()}


class SessionValue(_Body):
    session: int | None


class SessionPick(_Body):
    session: int | None
    ties: list[int] = Field(default_factory=list)
    """Other sessions with the same count (a ranking's ties are stated, never hidden)."""


class EventAtValue(_Body):
    session: int
    event: Literal["APPEAR", "DISAPPEAR", "MOVE", "NONE", "REAPPEAR"]
    from_: Position | None = Field(alias="from")
    to: Position | None


class BoolValue(_Body):
    value: bool


class CountValue(_Body):
    count: int


class ObjectRefView(_Body):
    object: str
    """The label."""
    track_id: str | None


class LeaderValue(_Body):
    object: str
    track_id: str | None
    count: int
    ties: list[ObjectRefView] = Field(default_factory=list)
    """Other objects with the same count."""


class LocationValue(_Body):
    position: Position | None
    as_of_session: int | None


class PositionRow(_Body):
    session: int
    present: bool
    position: Position | None


class TrajectoryValue(_Body):
    positions: list[PositionRow]


class ChangeView(_Body):
    track_id: str | None
    label: str | None
    session: int
    position: Position | None
    """Where it went (APPEAR, MOVE, REAPPEAR) or was last seen (DISAPPEAR)."""


class SessionDiffValue(_Body):
    session_from: int
    """Changes after this session ..."""
    session_to: int
    """... up to and including this one."""
    total: int
    changes: dict[str, list[ChangeView]]
    """State changes grouped by event type (APPEAR, DISAPPEAR, MOVE, REAPPEAR); types with none left out."""


class InventoryItem(_Body):
    track_id: str
    label: str
    position: Position | None


class InventoryValue(_Body):
    as_of_session: int | None
    count: int
    """Objects present at that session (of `label`, when one is counted)."""
    objects: list[InventoryItem]
    omitted: int = 0
    """Present objects left out of `objects` (the list is capped; `count` counts them all)."""
    label: str | None = None
    """The label counted ("How many cars ...?"); null: every object."""


class DisappearanceValue(_Body):
    sessions: list[int]
    """Sessions in which it went missing (its DISAPPEAR events); empty when it never did."""
    reappeared: list[int]
    present_now: bool


class StableSetValue(_Body):
    moves: int | None
    """The fewest moves any object made (0: these objects never moved); null when the memory holds none."""
    objects: list[ObjectRefView]
    """Every object with that many moves (all tied)."""


class MissingItem(_Body):
    object: str
    """The label."""
    track_id: str | None
    session: int
    """The session it went missing in (its latest DISAPPEAR)."""


class MissingSetValue(_Body):
    objects: list[MissingItem]
    """Every object seen gone and not seen back (empty: nothing is missing). Objects outside the latest sessions'
    coverage are not among them: nobody saw them gone."""


class SessionsValue(_Body):
    count: int
    """Sessions recorded."""
    first: int | None
    last: int | None
    held: list[int]
    """Sessions the integrity check held (their frame did not match the memory's: nothing in them was applied)."""
    realigned: list[int]
    """Sessions held and then corrected by their estimated frame error (`ingest --realign`)."""
    unverifiable: list[int]
    """Sessions with too few stable objects to check their frame (the first session is one)."""
    session: int | None = None
    """The session the question named, if any, and its check's outcome (`status`)."""
    status: IntegrityStatus | None = None


class PresenceValue(_Body):
    session_from: int
    session_to: int
    value: bool
    """Present in every session of the range."""
    present: list[int]
    absent: list[int]


class UnsupportedValue(_Body):
    kind: Literal["attribute", "not_understood", "language"]
    detail: str


B = TypeVar("B", bound=_Body)


class Candidate(_ToolModel, Generic[B]):
    """One of several tracks a description fits, with its own answer when the question was not narrowed."""

    track_id: str
    label: str
    position: Position | None = None
    near: str | None = None
    """The nearest stable object's label (how a person tells the candidates apart)."""
    chosen: bool = False
    """The candidate a narrowing phrase picked."""
    answer: B | None = None
    text: str | None = None


class QueryAnswer(_ToolModel):
    """A typed answer computed from memory: one subclass per type (`ANSWER_MODELS`), discriminated on `type`."""

    type: str
    answer: Any
    text: str
    candidates: list[Any] | None = None
    """Several tracks fit the object: each named, with its own answer unless a phrase narrowed them."""
    narrowed_by: str | None = None
    """The phrase that picked one candidate ("T0012", "the other", "near the sofa", "the one that moved")."""

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        if cls.model_fields["type"].annotation is str:  # the base (and tool wrappers of it): the whole union
            return {"type": "object", **handler(TypeAdapter(TypedAnswer).core_schema)}  # type: ignore[arg-type]
        return handler(core_schema)


ANSWER_BODIES: dict[str, type[_Body]] = {
    "first_appearance": SessionValue,
    "event_at": EventAtValue,
    "moved_at": BoolValue,
    "present_at": BoolValue,
    "reappeared_at": BoolValue,
    "stayed_at": BoolValue,
    "same_location": BoolValue,
    "landmark": BoolValue,
    "move_count": CountValue,
    "most_moved": LeaderValue,
    "most_stable": LeaderValue,
    "last_move": SessionValue,
    "current_location": LocationValue,
    "trajectory": TrajectoryValue,
    "busiest_session": SessionPick,
    "quietest_session": SessionPick,
    "session_diff": SessionDiffValue,
    "inventory": InventoryValue,
    "disappearance": DisappearanceValue,
    "stable_set": StableSetValue,
    "present_during": PresenceValue,
    "last_seen": SessionValue,
    "missing_set": MissingSetValue,
    "sessions": SessionsValue,
    "unsupported": UnsupportedValue,
}
"""The answer body of every type (`unsupported`: what the memory cannot answer, and why)."""

PER_OBJECT_TYPES = frozenset(ASK_TYPES) - {
    "most_moved",
    "most_stable",
    "busiest_session",
    "quietest_session",
    "session_diff",
    "inventory",
    "stable_set",
    "missing_set",
    "sessions",
}
"""Types about one object: a description that fits several tracks is answered per candidate."""


def _answer_model(qtype: str, body: type[_Body]) -> type[QueryAnswer]:
    name = "".join(p.capitalize() for p in qtype.split("_")) + "Answer"
    fields: dict[str, Any] = {
        "type": (Literal[qtype], qtype),  # type: ignore[valid-type]
        "answer": (body | None, ...) if qtype in PER_OBJECT_TYPES else (body, ...),
    }
    if qtype in PER_OBJECT_TYPES:
        fields["candidates"] = (list[Candidate[body]] | None, None)  # type: ignore[valid-type]
    else:
        fields["candidates"] = (None, None)
    model: type[QueryAnswer] = create_model(name, __base__=QueryAnswer, __doc__=f"The `{qtype}` answer.", **fields)
    return model


ANSWER_MODELS: dict[str, type[QueryAnswer]] = {t: _answer_model(t, b) for t, b in ANSWER_BODIES.items()}
"""One answer model per type; `answer` is null only when several candidates disagree (see `candidates`)."""
TypedAnswer = Annotated[Union[tuple(ANSWER_MODELS.values())], Field(discriminator="type")]  # type: ignore[valid-type]  # noqa: UP007


class AskToolCall(_ToolModel):
    name: str
    args: dict[str, Any]


class AskTokens(_ToolModel):
    prompt: int = 0
    completion: int = 0
    tool_output: int = 0
    """WordPiece tokens (all-MiniLM-L6-v2) of the tool results the answer consumed, as compact JSON."""


class AskResult(BaseModel):
    """`ltmem ask --json`: the question, then a typed answer's fields (`TypedAnswer`), the tool calls behind it
    and the tokens it cost. Its schema is the union's, one variant per type (`ask_json_schema`)."""

    question: str
    type: str | None
    answer: dict[str, Any] | None
    text: str
    candidates: list[dict[str, Any]] | None = None
    narrowed_by: str | None = None
    tool_calls: list[AskToolCall]
    tokens: AskTokens

    @model_serializer(mode="wrap")
    def _keep_type_and_answer(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # `type` and `answer` stay in the token-lean dump even when null (the schema requires them)
        data = handler(self)
        return {
            k: data[k] if k in data else getattr(self, k)
            for k in type(self).model_fields
            if k in data or k in ("type", "answer")
        }

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        return {"type": "object", **handler(TypeAdapter(_ask_union()).core_schema)}

    @classmethod
    def of(cls, question: str, typed: QueryAnswer, calls: list[AskToolCall], tokens: AskTokens) -> AskResult:
        fields: dict[str, Any] = {"answer": None, **typed.model_dump(mode="json", exclude_none=True)}
        return cls(question=question, **fields, tool_calls=calls, tokens=tokens)

    @property
    def answered(self) -> bool:
        """An answer for the question, or one per candidate (unsupported questions are not answered)."""
        return self.type != "unsupported" and (self.answer is not None or bool(self.candidates))

    def document(self) -> dict[str, Any]:
        """The `--json` document: optional fields only when set."""
        return self.model_dump(mode="json", exclude_none=True)


@cache
def _ask_union() -> Any:
    """Per type, the answer model plus the question, the tool calls and the tokens; discriminated on `type`."""
    extra = {
        "question": (str, ...),
        "tool_calls": (list[AskToolCall], ...),
        "tokens": (AskTokens, ...),
    }
    variants = [create_model(f"Ask{m.__name__}", __base__=m, **extra) for m in ANSWER_MODELS.values()]  # type: ignore[call-overload]
    return Annotated[Union[tuple(variants)], Field(discriminator="type")]  # type: ignore[valid-type]  # noqa: UP007


def ask_json_schema() -> dict[str, Any]:
    """The JSON Schema of `ltmem ask --json` and of the `ask` tool's result."""
    return {"type": "object", **TypeAdapter(_ask_union()).json_schema(mode="serialization")}
