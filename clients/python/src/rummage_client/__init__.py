"""Python client and RGB-D sensor bridge for rummage (Zenoh).

- :func:`connect` → :class:`Client`: planner state, dependency graph, map
  summary, start a retrieval (optionally with a target prior: ``near=``,
  ``region=``, ``behind=``), follow ``task/events``, or ``retrieve`` and wait.
- :mod:`rummage_client.bridge`: publish RGB-D frames from image files in the
  native rummage wire format (:mod:`rummage_client.codec`).
"""

from .client import (
    DEFAULT_CELL,
    DEFAULT_ENDPOINT,
    Client,
    EventStream,
    Keys,
    NoReply,
    RemoteError,
    RetrievalRefused,
    RummageError,
    WaitTimeout,
    client_config,
    connect,
)
from .messages import (
    ALGORITHMS,
    PHASES,
    TERMINAL_PHASES,
    DEFAULT_NEAR_RADIUS,
    ActionRecord,
    MoveCounts,
    PlannerState,
    TaskEvent,
    Timings,
    prior_json,
    task_request_json,
)

__version__ = "0.1.0"

__all__ = [
    "ALGORITHMS",
    "DEFAULT_CELL",
    "DEFAULT_ENDPOINT",
    "PHASES",
    "TERMINAL_PHASES",
    "ActionRecord",
    "Client",
    "DEFAULT_NEAR_RADIUS",
    "MoveCounts",
    "EventStream",
    "Keys",
    "NoReply",
    "PlannerState",
    "RemoteError",
    "RetrievalRefused",
    "RummageError",
    "TaskEvent",
    "Timings",
    "WaitTimeout",
    "client_config",
    "connect",
    "prior_json",
    "task_request_json",
]
