"""A synchronous client of the rummage services over Zenoh.

>>> import rummage_client
>>> with rummage_client.connect("tcp/127.0.0.1:7447", cell="cell0") as c:
...     with c.events() as events:
...         task = c.start_retrieval(time_limit_s=120)
...         for ev in events.follow(task, timeout=180):
...             print(ev.phase, ev.message)
...     print(c.planner_state().phase)

Every query has an explicit timeout (seconds); nothing blocks forever.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from typing import Any, Callable, Dict, Iterable, Iterator, List, Optional, Sequence, Union

import zenoh

from .messages import PlannerState, TaskEvent, task_request_json

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_CELL = "cell0"
#: Default timeout of one query (s).
DEFAULT_TIMEOUT = 5.0

_BAD_SEGMENT_CHARS = set("/*$?#")


class RummageError(Exception):
    """Base class of the client's errors."""


class NoReply(RummageError):
    """A query got no answer within its timeout (is the service running?)."""

    def __init__(self, key: str, timeout: float) -> None:
        super().__init__(f"no reply on `{key}` within {timeout:g} s (is the service running?)")
        self.key = key
        self.timeout = timeout


class RemoteError(RummageError):
    """The service answered with an error (e.g. mapping's "no map yet")."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"`{key}` answered with an error: {message}")
        self.key = key
        self.message = message


class RetrievalRefused(RummageError):
    """The task planner refused a retrieval (``{"refused": {"reason": …}}``)."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"retrieval refused: {reason}")
        self.reason = reason


class WaitTimeout(RummageError, TimeoutError):
    """A wait for a task to finish (or an event to arrive) ran out of time."""


def check_segment(name: str, what: str) -> str:
    """Checks that ``name`` can be one key segment (cell, camera, worker id)."""
    if not name or any(c in _BAD_SEGMENT_CHARS or c.isspace() for c in name):
        raise ValueError(
            f"{what} `{name}` cannot be a key segment: use a non-empty name "
            "without '/', '*', '$', '?', '#' or spaces"
        )
    return name


def client_config(endpoints: Union[str, List[str]], config_file: Optional[str] = None) -> zenoh.Config:
    """A Zenoh configuration: client mode, the given router endpoints, multicast scouting off.

    ``config_file`` (json5) is loaded first, like the services' ``bus.zenoh_config``;
    mode, endpoints and scouting override it.
    """
    eps = [endpoints] if isinstance(endpoints, str) else list(endpoints)
    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps(eps))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


def _task_id_of(reply: Any, ok: str, what: str) -> str:
    """The task id of a ``{ok: {"task_id": …}}`` reply; raises
    :class:`RetrievalRefused` for ``{"refused": {"reason": …}}``."""
    if isinstance(reply, dict) and ok in reply:
        return str(reply[ok]["task_id"])
    if isinstance(reply, dict) and "refused" in reply:
        raise RetrievalRefused(str(reply["refused"].get("reason", "")))
    raise RummageError(f"unexpected {what} reply: {reply!r}")


class Keys:
    """Key expressions of one work cell (``rummage_msgs::keys::Keys``)."""

    def __init__(self, cell: str = DEFAULT_CELL) -> None:
        self.cell = check_segment(cell, "cell")
        self.prefix = f"rummage/{cell}"

    def key(self, rest: str) -> str:
        return f"{self.prefix}/{rest}"

    def rgbd(self, camera: str) -> str:
        return self.key(f"sensor/{check_segment(camera, 'camera')}/rgbd")

    def capture(self, camera: str) -> str:
        return self.key(f"sensor/{check_segment(camera, 'camera')}/capture")

    @property
    def models(self) -> str:
        return self.key("models")

    @property
    def objects(self) -> str:
        return self.key("perception/objects")

    @property
    def map_summary(self) -> str:
        return self.key("map/summary")

    @property
    def map_latest(self) -> str:
        return self.key("map/latest")

    @property
    def task_retrieve(self) -> str:
        return self.key("task/retrieve")

    @property
    def task_cancel(self) -> str:
        return self.key("task/cancel")

    @property
    def task_events(self) -> str:
        return self.key("task/events")

    @property
    def planner_state(self) -> str:
        return self.key("planner/state")

    @property
    def planner_graph(self) -> str:
        return self.key("planner/graph")

    @property
    def robot_stats(self) -> str:
        return self.key("robot/stats")

    @property
    def workers_alive(self) -> str:
        return self.key("motion/alive/*")


class EventStream:
    """``TaskEvent``s from ``task/events``, queued from the moment of subscription.

    Iterate it (``for ev in stream``: blocks until the stream is closed), or
    use :meth:`next` / :meth:`follow` with timeouts. Use as a context manager
    or call :meth:`close`.
    """

    def __init__(self, session: zenoh.Session, key: str, maxsize: int = 10_000) -> None:
        self._q: "queue.Queue[Optional[TaskEvent]]" = queue.Queue(maxsize)
        self._closed = threading.Event()
        self.malformed = 0
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            ev = TaskEvent.from_json(json.loads(sample.payload.to_bytes()))
        except (ValueError, KeyError, TypeError):
            self.malformed += 1
            return
        try:
            self._q.put_nowait(ev)
        except queue.Full:
            pass  # a consumer that stopped reading loses events, not memory

    def next(self, timeout: Optional[float] = None) -> TaskEvent:
        """The next event; raises :class:`WaitTimeout` after ``timeout`` seconds."""
        if self._closed.is_set() and self._q.empty():
            raise StopIteration
        try:
            ev = self._q.get(timeout=timeout)
        except queue.Empty:
            raise WaitTimeout(f"no task event within {timeout:g} s") from None
        if ev is None:
            raise StopIteration
        return ev

    def follow(self, task_id: Optional[str] = None, timeout: float = 600.0) -> Iterator[TaskEvent]:
        """Yields events (of ``task_id`` if given) until one is terminal.

        Raises :class:`WaitTimeout` if the task is not over ``timeout`` seconds from now.
        """
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise WaitTimeout(f"task {task_id or ''} not finished within {timeout:g} s")
            ev = self.next(timeout=left)
            if task_id is not None and ev.task_id != task_id:
                continue
            yield ev
            if ev.terminal:
                return

    def __iter__(self) -> Iterator[TaskEvent]:
        while True:
            try:
                yield self.next()
            except StopIteration:
                return

    def close(self) -> None:
        if not self._closed.is_set():
            self._closed.set()
            try:
                self._sub.undeclare()
            except zenoh.ZError:
                pass
            try:
                self._q.put_nowait(None)
            except queue.Full:
                pass

    def __enter__(self) -> "EventStream":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Client:
    """A session with one work cell. Create with :func:`connect`."""

    def __init__(self, session: zenoh.Session, cell: str = DEFAULT_CELL, timeout: float = DEFAULT_TIMEOUT) -> None:
        self.session = session
        self.keys = Keys(cell)
        self.timeout = timeout

    @property
    def cell(self) -> str:
        return self.keys.cell

    # -- queries ---------------------------------------------------------

    def query(
        self,
        key: str,
        *,
        parameters: Optional[str] = None,
        payload: Optional[bytes] = None,
        encoding: Optional[Union[str, zenoh.Encoding]] = None,
        timeout: Optional[float] = None,
    ) -> zenoh.Sample:
        """The first successful reply to a query on ``key``.

        Raises :class:`RemoteError` if the answerer replied with an error and
        :class:`NoReply` if nobody answered within ``timeout`` seconds.
        """
        t = self.timeout if timeout is None else float(timeout)
        selector = f"{key}?{parameters}" if parameters else key
        kwargs: Dict[str, Any] = {"timeout": t}
        if payload is not None:
            kwargs["payload"] = payload
            if encoding is not None:
                kwargs["encoding"] = (
                    encoding if isinstance(encoding, zenoh.Encoding) else zenoh.Encoding(encoding)
                )
        replies = self.session.get(selector, **kwargs)
        error: Optional[str] = None
        for reply in replies:
            ok = reply.ok
            if ok is not None:
                return ok
            err = reply.err
            if err is not None and error is None:
                error = err.payload.to_bytes().decode("utf-8", "replace")
        if error is not None:
            raise RemoteError(key, error)
        raise NoReply(key, t)

    def query_json(self, key: str, *, timeout: Optional[float] = None, **kw: Any) -> Any:
        sample = self.query(key, timeout=timeout, **kw)
        try:
            return json.loads(sample.payload.to_bytes())
        except ValueError as e:
            raise RummageError(f"`{key}` answered with invalid JSON: {e}") from None

    def planner_state_json(self, timeout: Optional[float] = None) -> Dict[str, Any]:
        """``planner/state`` as decoded JSON."""
        return self.query_json(self.keys.planner_state, timeout=timeout)

    def planner_state(self, timeout: Optional[float] = None) -> PlannerState:
        """``planner/state`` as a :class:`PlannerState`."""
        return PlannerState.from_json(self.planner_state_json(timeout))

    def graph(self, format: str = "json", timeout: Optional[float] = None) -> Union[Dict[str, Any], str]:
        """The current dependency graph: a JSON dict, or DOT text with ``format="dot"``."""
        if format == "json":
            return self.query_json(self.keys.planner_graph, timeout=timeout)
        if format == "dot":
            s = self.query(self.keys.planner_graph, parameters="format=dot", timeout=timeout)
            return s.payload.to_bytes().decode("utf-8")
        raise ValueError(f"unknown graph format {format!r}: expected 'json' or 'dot'")

    def map_summary(self, timeout: Optional[float] = None) -> Dict[str, Any]:
        """Mapping's JSON ``MapSummary``; :class:`RemoteError` ("no map yet") before the first frame."""
        return self.query_json(self.keys.map_summary, timeout=timeout)

    def robot_stats(self, timeout: Optional[float] = None) -> Dict[str, Any]:
        """The robot driver's JSON ``DriverStats``."""
        return self.query_json(self.keys.robot_stats, timeout=timeout)

    def workers(self, timeout: Optional[float] = None) -> List[str]:
        """Ids of the live motion-planner workers (liveliness tokens ``motion/alive/<id>``)."""
        t = self.timeout if timeout is None else float(timeout)
        out = []
        for reply in self.session.liveliness().get(self.keys.workers_alive, timeout=t):
            if reply.ok is not None:
                out.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return sorted(set(out))

    def capture_raw(self, camera: str = "camera0", with_segmentation: bool = False,
                    timeout: Optional[float] = None) -> bytes:
        """A fresh frame from the camera's owner (``sensor/<camera>/capture``), as native wire bytes."""
        from .codec import MessageKind, Writer, envelope, schema

        w = Writer()
        w.string(camera)
        w.bool(with_segmentation)
        s = self.query(
            self.keys.capture(camera),
            payload=envelope(MessageKind.CAPTURE_REQUEST, w.getvalue()),
            encoding=f"application/octet-stream;{schema('CaptureRequest')}",
            timeout=timeout,
        )
        return s.payload.to_bytes()

    def capture(self, camera: str = "camera0", with_segmentation: bool = False,
                timeout: Optional[float] = None) -> "Any":
        """A fresh frame, decoded (:class:`rummage_client.bridge.RgbdFrame`)."""
        from .bridge import decode_rgbd_frame

        return decode_rgbd_frame(self.capture_raw(camera, with_segmentation, timeout))

    # -- tasks -----------------------------------------------------------

    def start_retrieval(
        self,
        target: Union[str, int] = "target",
        algorithm: Optional[str] = None,
        seed: Optional[int] = None,
        time_limit_s: Optional[float] = None,
        timeout: Optional[float] = None,
        near: Optional[Sequence[float]] = None,
        region: Optional[Sequence[float]] = None,
        behind: Union[None, int, Iterable[int]] = None,
        prior: Optional[Dict[str, Any]] = None,
    ) -> str:
        """Asks the task planner to retrieve ``target`` (model name or id); returns the task id.

        ``near=(x, y)`` or ``(x, y, r)``, ``region=(x0, y0, x1, y1)``,
        ``behind=<object id>`` and ``prior={"regions": [...]}`` say where the
        target probably is (table coordinates, m; see
        :func:`rummage_client.messages.prior_json`).

        Raises :class:`RetrievalRefused` with the planner's reason, e.g. when a
        retrieval is already running or the prior is unusable.
        """
        req = task_request_json(target, algorithm, seed, time_limit_s, near, region, behind, prior)
        reply = self.query_json(
            self.keys.task_retrieve,
            payload=json.dumps(req).encode(),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            timeout=timeout,
        )
        return _task_id_of(reply, "accepted", "task")

    def retrieve(
        self,
        target: Union[str, int] = "target",
        *,
        algorithm: Optional[str] = None,
        seed: Optional[int] = None,
        time_limit_s: Optional[float] = None,
        near: Optional[Sequence[float]] = None,
        region: Optional[Sequence[float]] = None,
        behind: Union[None, int, Iterable[int]] = None,
        prior: Optional[Dict[str, Any]] = None,
        timeout: float = 600.0,
    ) -> PlannerState:
        """Starts a retrieval (as :meth:`start_retrieval`) and waits until it is over.

        Returns the final :class:`PlannerState` (check ``phase`` for
        ``"succeeded"``); raises :class:`RetrievalRefused` if it was not
        started and :class:`WaitTimeout` if it is not over after ``timeout`` s.
        """
        deadline = time.monotonic() + timeout
        task_id = self.start_retrieval(
            target,
            algorithm=algorithm,
            seed=seed,
            time_limit_s=time_limit_s,
            near=near,
            region=region,
            behind=behind,
            prior=prior,
        )
        return self.wait_done(timeout=max(deadline - time.monotonic(), 0.1), task_id=task_id)

    def cancel(self, task_id: Optional[str] = None, timeout: float = 10.0) -> str:
        """Cancels the running retrieval (only ``task_id``, if given): it stops
        after its current action and puts down what it holds, then ends with
        the failure ``"cancelled"``. Returns the id of the task that stops;
        raises :class:`RetrievalRefused` when nothing (or another task) runs.
        Follow it to its end with :meth:`wait_done`."""
        reply = self.query_json(
            self.keys.task_cancel,
            payload=json.dumps({"task_id": task_id}).encode(),
            encoding=zenoh.Encoding.APPLICATION_JSON,
            timeout=timeout,
        )
        return _task_id_of(reply, "cancelling", "cancel")

    def events(self) -> EventStream:
        """Subscribes to ``task/events``; events are queued from now on."""
        return EventStream(self.session, self.keys.task_events)

    def on_event(self, callback: Callable[[TaskEvent], None]) -> Any:
        """Calls ``callback`` (on a Zenoh thread) for every event; returns the subscriber
        (``undeclare()`` it to stop)."""

        def cb(sample: zenoh.Sample) -> None:
            try:
                ev = TaskEvent.from_json(json.loads(sample.payload.to_bytes()))
            except (ValueError, KeyError, TypeError):
                return
            callback(ev)

        return self.session.declare_subscriber(self.keys.task_events, cb)

    def wait_done(
        self,
        timeout: float,
        task_id: Optional[str] = None,
        poll_s: float = 0.25,
    ) -> PlannerState:
        """Polls ``planner/state`` until the task (``task_id``, or the current one) is over.

        Returns the final state; raises :class:`WaitTimeout` after ``timeout`` s.
        """
        deadline = time.monotonic() + timeout
        last: Optional[PlannerState] = None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                phase = last.phase if last else "unknown"
                raise WaitTimeout(f"task not finished within {timeout:g} s (phase {phase})")
            try:
                last = self.planner_state(timeout=min(self.timeout, max(left, 0.1)))
            except NoReply:
                last = None
            if last is not None and last.terminal and (task_id is None or last.task_id == task_id):
                return last
            time.sleep(min(poll_s, max(deadline - time.monotonic(), 0)))

    def wait_ready(self, timeout: float = 60.0, workers: int = 0) -> PlannerState:
        """Waits until the task planner answers (and ``workers`` motion planners are alive)."""
        deadline = time.monotonic() + timeout
        err: Optional[Exception] = None
        while time.monotonic() < deadline:
            try:
                st = self.planner_state(timeout=2.0)
                if len(self.workers(timeout=2.0)) >= workers:
                    return st
                err = RummageError(f"fewer than {workers} motion-planner workers alive")
            except RummageError as e:
                err = e
            time.sleep(0.25)
        raise WaitTimeout(f"system not ready within {timeout:g} s: {err}")

    # -- lifetime --------------------------------------------------------

    def close(self) -> None:
        try:
            self.session.close()
        except zenoh.ZError:
            pass

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def connect(
    endpoint: Union[str, List[str]] = DEFAULT_ENDPOINT,
    cell: str = DEFAULT_CELL,
    timeout: float = DEFAULT_TIMEOUT,
    zenoh_config: Optional[str] = None,
) -> Client:
    """Opens a Zenoh client session to the router at ``endpoint`` for work cell ``cell``.

    ``timeout`` is the default timeout of every query (s); ``zenoh_config``
    an optional json5 file applied first (TLS, access control, …).
    """
    check_segment(cell, "cell")
    session = zenoh.open(client_config(endpoint, zenoh_config))
    return Client(session, cell, timeout)
