"""Python client and RGB-D sensor bridge for rummage (Zenoh).

- :func:`connect` → :class:`Client`: planner state, dependency graph, map
  summary, start a retrieval, follow ``task/events``.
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
    ActionRecord,
    PlannerState,
    TaskEvent,
    Timings,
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
    "task_request_json",
]
