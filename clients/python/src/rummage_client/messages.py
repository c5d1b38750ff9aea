"""Typed views of rummage's client-facing JSON messages.

The JSON is what serde produces for the Rust types in ``shared/msgs``:
field names are the Rust field names, enums are externally tagged (a unit
variant is a string such as ``"idle"``, a variant with fields is a one-key
object such as ``{"refused": {"reason": "…"}}``). Every dataclass keeps the
decoded JSON in ``raw`` so fields added later are not lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

#: Phases of Algorithm 1 (``Phase``, snake_case).
PHASES = (
    "idle",
    "sensing",
    "ranking",
    "try_move_one",
    "move_or_placeback",
    "retrieving",
    "succeeded",
    "failed",
)
#: Phases after which a task is over.
TERMINAL_PHASES = frozenset({"succeeded", "failed"})
#: Retrieval algorithms (``Algorithm``, kebab-case).
ALGORITHMS = ("rc-heuristic", "rc-uniform", "random")
#: Radius of ``near=(x, y)`` when none is given (m), as ``rummage retrieve --near``.
DEFAULT_NEAR_RADIUS = 0.05


def _variant(value: Any) -> Tuple[str, Dict[str, Any]]:
    """Splits an externally tagged enum value into (variant, fields)."""
    if isinstance(value, str):
        return value, {}
    if isinstance(value, dict) and len(value) == 1:
        (name, fields), = value.items()
        return name, fields if isinstance(fields, dict) else {"value": fields}
    raise ValueError(f"not an externally tagged enum value: {value!r}")


@dataclass(frozen=True)
class TaskEvent:
    """A progress event from ``task/events``."""

    task_id: str
    seq: int
    phase: str
    iteration: int
    message: str
    raw: Dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def terminal(self) -> bool:
        """True when the task is over (succeeded or failed)."""
        return self.phase in TERMINAL_PHASES

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "TaskEvent":
        return cls(
            task_id=str(d["task_id"]),
            seq=int(d["seq"]),
            phase=str(d["phase"]),
            iteration=int(d["iteration"]),
            message=str(d.get("message", "")),
            raw=d,
        )


@dataclass(frozen=True)
class ActionRecord:
    """One entry of the planner's action log."""

    index: int
    iteration: int
    kind: str
    object: Optional[int]
    outcome: str
    outcome_reason: Optional[str]
    planning_s: float
    execution_s: float
    description: str

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "ActionRecord":
        outcome, fields = _variant(d["outcome"])
        return cls(
            index=int(d["index"]),
            iteration=int(d["iteration"]),
            kind=str(d["kind"]),
            object=d.get("object"),
            outcome=outcome,
            outcome_reason=fields.get("reason"),
            planning_s=float(d.get("planning_s", 0.0)),
            execution_s=float(d.get("execution_s", 0.0)),
            description=str(d.get("description", "")),
        )


@dataclass(frozen=True)
class Timings:
    planning_s: float = 0.0
    execution_s: float = 0.0
    wall_s: float = 0.0


@dataclass(frozen=True)
class MoveCounts:
    """How much the robot moved objects that are not the target (``MoveCounts``)."""

    #: Executed relocations: picks that ended in a place or a put-back (the retrieve not counted).
    moves: int = 0
    #: Distinct objects relocated.
    objects_moved: int = 0
    #: The most relocations of any one object.
    max_moves_one_object: int = 0

    @classmethod
    def from_json(cls, d: Optional[Dict[str, Any]]) -> "MoveCounts":
        d = d or {}
        return cls(
            moves=int(d.get("moves", 0)),
            objects_moved=int(d.get("objects_moved", 0)),
            max_moves_one_object=int(d.get("max_moves_one_object", 0)),
        )


@dataclass(frozen=True)
class PlannerState:
    """The task planner's state (``planner/state``)."""

    task_id: Optional[str]
    phase: str
    iteration: int
    algorithm: str
    #: ``"undiscovered"``, ``"discovered"`` or ``"retrieved"``.
    target: str
    #: Perception's id of the target once discovered.
    target_object: Optional[int]
    actions: List[ActionRecord]
    #: The current dependency graph as JSON (``None`` before the first ranking).
    graph: Optional[Dict[str, Any]]
    timings: Timings
    failure: Optional[str]
    #: The task's target prior as JSON (``{"regions": [...]}``), ``None`` without one.
    prior: Optional[Dict[str, Any]] = None
    #: Relocations so far.
    moves: MoveCounts = field(default_factory=MoveCounts)
    raw: Dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def terminal(self) -> bool:
        return self.phase in TERMINAL_PHASES

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "PlannerState":
        target, tf = _variant(d.get("target", "undiscovered"))
        t = d.get("timings") or {}
        return cls(
            task_id=d.get("task_id"),
            phase=str(d["phase"]),
            iteration=int(d.get("iteration", 0)),
            algorithm=str(d.get("algorithm", "")),
            target=target,
            target_object=tf.get("object"),
            actions=[ActionRecord.from_json(a) for a in d.get("actions") or []],
            graph=d.get("graph"),
            timings=Timings(
                planning_s=float(t.get("planning_s", 0.0)),
                execution_s=float(t.get("execution_s", 0.0)),
                wall_s=float(t.get("wall_s", 0.0)),
            ),
            failure=d.get("failure"),
            prior=d.get("prior"),
            moves=MoveCounts.from_json(d.get("moves")),
            raw=d,
        )


def _numbers(value: Sequence[float], lengths: Tuple[int, ...], what: str) -> List[float]:
    """``value`` as a list of floats of one of ``lengths``; ``TypeError``/``ValueError`` otherwise."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise TypeError(f"{what} must be a tuple of numbers")
    if len(value) not in lengths:
        raise ValueError(f"{what} needs {' or '.join(map(str, lengths))} numbers, got {len(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TypeError(f"{what} must be a tuple of numbers, got {v!r}")
        out.append(float(v))
    return out


def prior_json(
    near: Optional[Sequence[float]] = None,
    region: Optional[Sequence[float]] = None,
    behind: Union[None, int, Iterable[int]] = None,
    prior: Optional[Dict[str, Any]] = None,
) -> Optional[Dict[str, Any]]:
    """A JSON ``TargetPrior``, or ``None`` when nothing is given.

    ``near`` is ``(x, y)`` or ``(x, y, r)`` (m; ``r`` defaults to
    :data:`DEFAULT_NEAR_RADIUS`), ``region`` a box ``(x0, y0, x1, y1)``,
    ``behind`` an object id (or several): each becomes a region of weight 1,
    after those of ``prior`` (a ``{"regions": [...]}`` dict passed as is).
    Only the form is checked here; the task planner checks the values
    (a radius ≤ 0 or an empty box is refused with a reason naming the prior).
    """
    regions: List[Dict[str, Any]] = []
    if prior is not None:
        if not isinstance(prior, dict) or not isinstance(prior.get("regions"), list):
            raise TypeError('prior must be a dict {"regions": [...]}')
        regions.extend(prior["regions"])
    if near is not None:
        v = _numbers(near, (2, 3), "near")
        r = v[2] if len(v) == 3 else DEFAULT_NEAR_RADIUS
        regions.append({"disc": {"centre": v[:2], "radius": r, "weight": 1.0}})
    if region is not None:
        v = _numbers(region, (4,), "region")
        regions.append({"box": {"min": v[:2], "max": v[2:], "weight": 1.0}})
    if behind is not None:
        ids = [behind] if isinstance(behind, int) else list(behind)
        for o in ids:
            if isinstance(o, bool) or not isinstance(o, int) or not 0 <= o <= 0xFFFF_FFFF:
                raise ValueError(f"behind must be object ids (unsigned 32-bit), got {o!r}")
            regions.append({"behind": {"object": o, "weight": 1.0}})
    if prior is None and not regions:
        return None
    return {"regions": regions}


def task_request_json(
    target: Union[str, int] = "target",
    algorithm: Optional[str] = None,
    seed: Optional[int] = None,
    time_limit_s: Optional[float] = None,
    near: Optional[Sequence[float]] = None,
    region: Optional[Sequence[float]] = None,
    behind: Union[None, int, Iterable[int]] = None,
    prior: Optional[Dict[str, Any]] = None,
) -> Dict[str, Any]:
    """A JSON ``TaskRequest``: target by model name (str) or model id (int),
    and an optional target prior (see :func:`prior_json`)."""
    if isinstance(target, bool):
        raise TypeError("target must be a model name (str) or a model id (int)")
    if isinstance(target, int):
        spec: Dict[str, Any] = {"model": target}
    elif isinstance(target, str):
        spec = {"name": target}
    else:
        raise TypeError("target must be a model name (str) or a model id (int)")
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}: expected one of {', '.join(ALGORITHMS)}")
    if seed is not None and not 0 <= int(seed) <= 0xFFFF_FFFF_FFFF_FFFF:
        raise ValueError("seed must be an unsigned 64-bit integer")
    if time_limit_s is not None and not float(time_limit_s) > 0:
        raise ValueError("time_limit_s must be positive")
    return {
        "target": spec,
        "algorithm": algorithm,
        "seed": None if seed is None else int(seed),
        "time_limit_s": None if time_limit_s is None else float(time_limit_s),
        "prior": prior_json(near, region, behind, prior),
    }
