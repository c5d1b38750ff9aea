"""Typed views of rummage's client-facing JSON messages.

The JSON is what serde produces for the Rust types in ``shared/msgs``:
field names are the Rust field names, enums are externally tagged (a unit
variant is a string such as ``"idle"``, a variant with fields is a one-key
object such as ``{"refused": {"reason": "…"}}``). Every dataclass keeps the
decoded JSON in ``raw`` so fields added later are not lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple, Union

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
            raw=d,
        )


def task_request_json(
    target: Union[str, int] = "target",
    algorithm: Optional[str] = None,
    seed: Optional[int] = None,
    time_limit_s: Optional[float] = None,
) -> Dict[str, Any]:
    """A JSON ``TaskRequest``: target by model name (str) or model id (int)."""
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
    }
