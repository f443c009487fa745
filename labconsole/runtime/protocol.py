"""What crosses between the console and a trial: plain records, and their wire form.

Every record is a frozen dataclass of plain values (str, numbers, None, bool, JSON-like dicts
and lists, bytes where a field says so). A trial backend hands records to the console's sink;
only ``labconsole.app`` turns them into Textual messages. When the lab runs in a child process
(``lab_host`` / ``lab_client``) each record travels as one frame: :func:`pack` makes it JSON
bytes, :func:`unpack` makes it the same record again, and anything else raises
:class:`ProtocolError`. Standard library only: no class, widget or array crosses the boundary.

Free-form payloads (an event, a result, an action) are JSON values, which is what the event
stream is by contract (docs/contracts.md): a tuple inside one arrives as a list.
"""

from __future__ import annotations

import base64
import json
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any, Callable

JSON = Any  # a JSON value: dict with str keys, list, str, int, float, bool, None


class ProtocolError(ValueError):
    """A frame that is not a record of this protocol (the message says what was wrong)."""


# ---------------------------------------------------------------------------------------- lab -> console


@dataclass(frozen=True)
class TrialEvent:
    """One event of the trial's stream (``sensor`` and ``camera`` come as their own records)."""

    event: dict[str, JSON]


@dataclass(frozen=True)
class SeriesUpdate:
    """The instrument series so far: ``points[q]`` lists (t_lab s, value) for pH, EC, balance g.

    Each update replaces the previous one, so a consumer may drop all but the latest.
    """

    points: dict[str, list[tuple[float, float]]]
    t_lab: float


@dataclass(frozen=True)
class CameraThumbnail:
    """The latest camera frame shrunk to a thumbnail: ``rgb`` is row-major RGB uint8 bytes,
    ``height * width * 3`` long, or None when the frame could not be decoded."""

    t_lab: float
    seq: int
    width: int
    height: int
    rgb: bytes | None


@dataclass(frozen=True)
class ApprovalRequest:
    """The trial waits for a person to approve, veto or edit ``action``.

    ``context`` has ``step``, ``intent``, ``verdict`` and ``routed_by`` (the mode or rule that
    sent it to a person); never the state (it is on the event stream already).
    """

    action: dict[str, JSON]
    context: dict[str, JSON]


@dataclass(frozen=True)
class AssistanceRequest:
    """The trial waits for the person at the console to do a job at the bench, or say they cannot.

    ``request`` is the agent's ``request_assistance`` arguments (``request``, ``target``,
    ``reason``: the reason is the agent's own text, shown as data); ``context`` has ``step``.
    """

    request: dict[str, JSON]
    context: dict[str, JSON]


@dataclass(frozen=True)
class Prediction:
    """What a copy of the lab did with a pending action (see ``runtime/preview.py``): readings
    a person could see before and after (g, pH, uS/cm), what is held, the fault, lab time (s)."""

    action: dict[str, JSON]
    ok: bool
    fault: str | None
    message: str
    lab_time_s: float
    before: dict[str, JSON]
    after: dict[str, JSON]
    feedback: dict[str, JSON] = field(default_factory=dict)
    wall_s: float = 0.0
    error: str | None = None  # the preview itself failed (not the action)

    def lines(self) -> list[tuple[str, str]]:
        """(label, text) rows for the Proposal pane."""
        if self.error:
            return [("preview", f"unavailable: {self.error}")]
        rows = [("outcome", ("ok" if self.ok else f"FAULT {self.fault}: {self.message}") + f" after {self.lab_time_s:.1f} s lab time")]
        for key, unit in READINGS:
            b, a = self.before.get(key), self.after.get(key)
            if b is None and a is None:
                continue
            if isinstance(a, (int, float)) and isinstance(b, (int, float)):
                rows.append((key, f"{b:.3f} -> {a:.3f} {unit} ({a - b:+.3f})".rstrip()))
            else:
                rows.append((key, f"{b} -> {a} {unit}".rstrip()))
        if self.before.get("holding") != self.after.get("holding"):
            rows.append(("holding", f"{self.before.get('holding')} -> {self.after.get('holding')}"))
        for key, value in self.feedback.items():
            # What the action itself reports (dispensed mass, poured mass, settled reading...);
            # readings and the gripper are compared above.
            if key not in _SHOWN_ABOVE:
                rows.append((key, f"{value:.3f}" if isinstance(value, float) else str(value)))
        return rows


#: Readings a prediction compares before and after (name, unit).
READINGS = (("balance_g", "g"), ("ph", ""), ("ec_us_cm", "uS/cm"))
_SHOWN_ABOVE = frozenset({"balance_g", "balance_stable", "ph", "ec_us_cm", "holding", "gripper", "tool_pose", "joint_pos"})


@dataclass(frozen=True)
class PreviewResult:
    """The predicted effect of the pending action whose hash is ``action_hash``."""

    action_hash: str
    prediction: Prediction


@dataclass(frozen=True)
class TrialEnded:
    """The trial ended: its result (``TrialResult.to_dict()``), or the error that stopped it."""

    result: dict[str, JSON] | None
    error: str | None = None


@dataclass(frozen=True)
class TrialClosed:
    """The lab process is done with the trial (lab and session tidied): it takes the next."""


@dataclass(frozen=True)
class BankReply:
    """The answer to :class:`BankCall` ``call_id``: a value, or the error message."""

    call_id: int
    value: JSON
    error: str | None = None


# ---------------------------------------------------------------------------------------- console -> lab


@dataclass(frozen=True)
class StartTrial:
    """Run ``spec`` (``RunSpec.to_dict()``) with this approval mode, rules and speed."""

    spec: dict[str, JSON]
    mode: str
    rules: list[dict[str, JSON]]
    speed: float | None


@dataclass(frozen=True)
class Decide:
    """A person's decision on the pending action: ``approve``, ``veto`` (with ``reason``) or
    ``edit`` (``action`` is the edited action)."""

    kind: str
    action: dict[str, JSON] | None = None
    reason: str = ""


@dataclass(frozen=True)
class AnswerAssistance:
    """The person's answer to the waiting :class:`AssistanceRequest`: done, or cannot (with ``note``)."""

    done: bool
    note: str = ""


@dataclass(frozen=True)
class RequestPreview:
    """Run ``action`` on a copy of the lab; ``holding`` is what the state says is held."""

    action: dict[str, JSON]
    holding: str | None
    action_hash: str


@dataclass(frozen=True)
class Pause:
    """Pause at the next checkpoint."""


@dataclass(frozen=True)
class Resume:
    """Go on after a pause (or cancel a pause not yet reached)."""


@dataclass(frozen=True)
class Stop:
    """Stop now: nothing more is dispatched; a pending request is cancelled."""


@dataclass(frozen=True)
class SetMode:
    """Switch the approval mode (``always``, ``risky``, ``never``)."""

    mode: str


@dataclass(frozen=True)
class SetRules:
    """Replace the approval rules (``ApprovalRule.to_dict()`` each)."""

    rules: list[dict[str, JSON]]


@dataclass(frozen=True)
class SetSpeed:
    """Lab seconds per wall second from now on (None: as fast as possible)."""

    speed: float | None


@dataclass(frozen=True)
class BankCall:
    """A call on the lab process's experience bank: ``sql``, ``get``, ``history`` (reads) or ``rollback`` (the console's undo)."""

    call_id: int
    method: str
    args: list[JSON]


@dataclass(frozen=True)
class Close:
    """The console is leaving: stop the trial, close lab and bank, exit."""


#: Records a trial hands to the console (through the sink, or over the wire).
TO_CONSOLE: tuple[type, ...] = (TrialEvent, SeriesUpdate, CameraThumbnail, ApprovalRequest, AssistanceRequest, PreviewResult, TrialEnded, TrialClosed, BankReply)
#: Records the console sends to the lab process.
TO_LAB: tuple[type, ...] = (StartTrial, Decide, AnswerAssistance, RequestPreview, Pause, Resume, Stop, SetMode, SetRules, SetSpeed, BankCall, Close)
#: Every record of the protocol, by the name its frames carry.
RECORDS: dict[str, type] = {cls.__name__: cls for cls in TO_CONSOLE + TO_LAB}

# Fields whose wire form is not their JSON form: (encode, decode) per record and field.
_Codec = tuple[Callable[[Any], Any], Callable[[Any], Any]]
_FIELD_CODECS: dict[type, dict[str, _Codec]] = {
    SeriesUpdate: {"points": (lambda p: p, lambda p: {str(q): [(t, v) for t, v in pts] for q, pts in p.items()})},
    CameraThumbnail: {"rgb": (lambda b: None if b is None else base64.b64encode(b).decode("ascii"),
                              lambda s: None if s is None else base64.b64decode(s, validate=True))},
    PreviewResult: {"prediction": (asdict, lambda d: Prediction(**d))},
}


def _plain(value: Any) -> Any:
    """JSON for the odd value inside a free-form payload: numpy scalars and arrays, SQL cells
    (datetime, Decimal, UUID...) as the text a person would read."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (bytes, bytearray)):
        return base64.b64encode(value).decode("ascii")
    if isinstance(value, (set, frozenset)):
        return sorted(value, key=str)
    return str(value)


def pack(record: Any) -> bytes:
    """One record as a frame: UTF-8 JSON ``{"record": NAME, "fields": {FIELD: VALUE, ...}}``.

    Raises:
        ProtocolError: ``record`` is not a record of this protocol.
    """
    cls = type(record)
    if RECORDS.get(cls.__name__) is not cls:
        raise ProtocolError(f"{cls.__name__} is not a record of the runtime protocol; send one of {', '.join(RECORDS)}")
    codecs = _FIELD_CODECS.get(cls, {})
    values: dict[str, Any] = {}
    for f in fields(record):
        value = getattr(record, f.name)
        values[f.name] = codecs[f.name][0](value) if f.name in codecs else value
    return json.dumps({"record": cls.__name__, "fields": values}, separators=(",", ":"), default=_plain).encode("utf-8")


def unpack(frame: bytes) -> Any:
    """The record :func:`pack` made.

    Raises:
        ProtocolError: not JSON, no known ``record`` name, missing or unknown fields, or a field
            that does not decode.
    """
    try:
        body = json.loads(frame)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"a frame is not JSON: {exc}") from None
    if not isinstance(body, dict) or not isinstance(body.get("record"), str) or not isinstance(body.get("fields"), dict) or len(body) != 2:
        raise ProtocolError('a frame is a JSON object {"record": NAME, "fields": {...}}')
    kind, body = body["record"], body["fields"]
    cls = RECORDS.get(kind)
    if cls is None:
        raise ProtocolError(f"unknown record {kind!r}; known: {', '.join(RECORDS)}")
    names = {f.name for f in fields(cls)}
    required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
    if unknown := set(body) - names:
        raise ProtocolError(f"{kind} has no field(s) {', '.join(sorted(unknown))}")
    if missing := required - set(body):
        raise ProtocolError(f"{kind} lacks field(s) {', '.join(sorted(missing))}")
    codecs = _FIELD_CODECS.get(cls, {})
    try:
        values = {k: codecs[k][1](v) if k in codecs else v for k, v in body.items()}
        return cls(**values)
    except (TypeError, ValueError, AttributeError) as exc:
        raise ProtocolError(f"{kind}: a field does not decode: {exc}") from None

