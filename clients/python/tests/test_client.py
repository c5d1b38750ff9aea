"""The Python client against a real system (router + six service processes)."""

from __future__ import annotations

import threading
import time

import pytest

import rummage_client as rc
from rummage_client.bridge import decode_rgbd_frame, encode_rgbd_frame

pytestmark = pytest.mark.system

RETRIEVAL_TIMEOUT = 240.0


def test_idle_state_before_any_task(system):
    st = system.client.planner_state()
    assert st.phase == "idle"
    assert st.task_id is None
    assert st.algorithm in rc.ALGORITHMS
    assert st.target == "undiscovered"
    assert st.actions == []
    assert sorted(system.client.workers()) == ["w0", "w1"]


def test_graph_before_any_task_is_empty(system):
    g = system.client.graph()
    assert isinstance(g, dict) and g.get("nodes", []) == []
    dot = system.client.graph("dot")
    assert dot.lstrip().startswith("digraph")


def test_bad_requests_are_rejected_client_side(system):
    with pytest.raises(ValueError):
        system.client.start_retrieval(algorithm="no-such-algorithm")
    with pytest.raises(ValueError):
        system.client.graph("svg")
    with pytest.raises(ValueError):
        rc.Keys("bad/cell")
    with pytest.raises(ValueError):
        system.client.start_retrieval(near=(0.8,))
    with pytest.raises(TypeError):
        system.client.start_retrieval(region="0,0,1,1")
    with pytest.raises(ValueError):
        system.client.start_retrieval(behind=-1)


def test_prior_json_forms():
    assert rc.prior_json() is None
    assert rc.task_request_json()["prior"] is None
    assert rc.prior_json(near=(0.9, 0.1)) == {
        "regions": [{"disc": {"centre": [0.9, 0.1], "radius": rc.DEFAULT_NEAR_RADIUS, "weight": 1.0}}]
    }
    p = rc.prior_json(
        near=(0.9, 0.1, 0.02),
        region=(0.5, -0.2, 0.6, 0.1),
        behind=[3, 4],
        prior={"regions": [{"behind": {"object": 1, "weight": 2.0}}]},
    )
    assert p["regions"] == [
        {"behind": {"object": 1, "weight": 2.0}},
        {"disc": {"centre": [0.9, 0.1], "radius": 0.02, "weight": 1.0}},
        {"box": {"min": [0.5, -0.2], "max": [0.6, 0.1], "weight": 1.0}},
        {"behind": {"object": 3, "weight": 1.0}},
        {"behind": {"object": 4, "weight": 1.0}},
    ]


def test_retrieval_protocol(system):
    """Start, a refused second start, events to a terminal phase, then state, graph and map."""
    c = system.client
    callback_events = []
    cb_sub = c.on_event(callback_events.append)
    try:
        with c.events() as events:
            task_id = c.start_retrieval("target", algorithm="rc-heuristic", seed=1, time_limit_s=30.0)
            assert task_id
            # The first task needs at least a capture, a perception and a mapping
            # round trip: a request sent right away must find it running.
            with pytest.raises(rc.RetrievalRefused) as refused:
                c.start_retrieval(time_limit_s=30.0)
            assert "already running" in refused.value.reason

            seen = list(events.follow(task_id, timeout=RETRIEVAL_TIMEOUT))
    finally:
        cb_sub.undeclare()

    assert seen, "no task events"
    assert all(e.task_id == task_id for e in seen)
    seqs = [e.seq for e in seen]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs), seqs
    assert seen[-1].phase in rc.TERMINAL_PHASES
    assert {"sensing", "ranking"} <= {e.phase for e in seen}
    assert any(e.task_id == task_id for e in callback_events), "callback subscription saw nothing"

    st = c.wait_done(timeout=30.0, task_id=task_id)
    assert st.task_id == task_id
    assert st.phase == seen[-1].phase
    assert st.algorithm == "rc-heuristic"
    assert st.iteration >= 1
    assert st.timings.wall_s > 0
    if st.phase == "failed":
        assert st.failure, "a failed task must say why"
        assert "fail" in seen[-1].message
    else:
        assert st.target == "retrieved"
    for a in st.actions:
        assert a.outcome in ("planned", "executed", "refused", "failed")
        if a.outcome in ("refused", "failed"):
            assert a.outcome_reason

    # The dependency graph of the last iteration, as JSON and as DOT.
    g = c.graph()
    assert {"iteration", "map_version", "nodes", "edges"} <= set(g)
    assert len(g["nodes"]) >= 1
    dot = c.graph("dot")
    assert dot.lstrip().startswith("digraph") and dot.rstrip().endswith("}")
    assert st.graph is not None and len(st.graph["nodes"]) == len(g["nodes"])

    # Mapping has incorporated the frames the task sensed.
    m = c.map_summary()
    assert m["version"] >= 1
    assert m["free"] + m["occupied"] + m["occluded"] + m["unknown"] > 0
    assert m["occupied"] > 0
    assert m["encoded_bytes"] > 0


def test_second_retrieval_after_the_first_is_accepted(system):
    c = system.client
    c.wait_done(timeout=RETRIEVAL_TIMEOUT)
    with c.events() as events:
        task_id = c.start_retrieval(algorithm="random", seed=3, time_limit_s=20.0)
        last = None
        for last in events.follow(task_id, timeout=RETRIEVAL_TIMEOUT):
            pass
    assert last is not None and last.terminal
    st = c.wait_done(timeout=30.0, task_id=task_id)
    assert st.algorithm == "random"
    assert st.phase == "succeeded" or st.failure


def test_concurrent_clients_read_state_while_a_task_runs(system):
    """A second client polls the state from another thread during a retrieval."""
    c = system.client
    c.wait_done(timeout=RETRIEVAL_TIMEOUT)
    phases = []
    errors = []
    stop = threading.Event()

    def poll():
        with rc.connect(system.endpoint, cell=system.cell) as other:
            while not stop.is_set():
                try:
                    phases.append(other.planner_state(timeout=5.0).phase)
                except rc.RummageError as e:  # pragma: no cover - reported below
                    errors.append(e)
                time.sleep(0.02)

    t = threading.Thread(target=poll, daemon=True)
    t.start()
    try:
        task_id = c.start_retrieval(time_limit_s=20.0)
        st = c.wait_done(timeout=RETRIEVAL_TIMEOUT, task_id=task_id)
    finally:
        stop.set()
        t.join(timeout=10)
    assert not errors, errors
    assert phases and st.terminal


def test_capture_round_trips_through_the_python_codec(system):
    """Frames encoded by Rust decode in Python and re-encode to the same bytes."""
    for seg in (False, True):
        raw = system.client.capture_raw("camera0", with_segmentation=seg, timeout=10.0)
        f = decode_rgbd_frame(raw)
        assert f.camera == "camera0"
        assert len(f.depth) == f.intrinsics.width * f.intrinsics.height
        assert f.color is not None and len(f.color) == 3 * len(f.depth)
        assert (f.segmentation is not None) == seg
        assert encode_rgbd_frame(f) == raw


def test_query_of_an_absent_service_times_out(system):
    with rc.connect(system.endpoint, cell=system.cell + "-nobody") as other:
        t0 = time.monotonic()
        with pytest.raises(rc.NoReply):
            other.planner_state(timeout=1.0)
        assert time.monotonic() - t0 < 10.0


def _relocations(st):
    return [a for a in st.actions if a.outcome == "executed" and a.kind in ("place", "place_back")]


def test_retrieve_with_a_near_prior_shows_the_prior_in_the_planner_state(system):
    """``client.retrieve(near=…)`` against the real services: the state carries the prior and the move counts."""
    c = system.client
    c.wait_done(timeout=RETRIEVAL_TIMEOUT)
    st = c.retrieve("target", algorithm="rc-heuristic", seed=1, time_limit_s=30.0,
                    near=(0.8, 0.05), timeout=RETRIEVAL_TIMEOUT)
    assert st.terminal and st.task_id
    assert st.prior == {
        "regions": [{"disc": {"centre": [0.8, 0.05], "radius": rc.DEFAULT_NEAR_RADIUS, "weight": 1.0}}]
    }, st.raw.get("prior")
    moved = _relocations(st)
    assert st.moves.moves == len(moved)
    assert st.moves.objects_moved == len({a.object for a in moved})
    assert st.moves.max_moves_one_object <= st.moves.moves


def test_a_bad_prior_is_refused_naming_the_prior(system):
    c = system.client
    c.wait_done(timeout=RETRIEVAL_TIMEOUT)
    with pytest.raises(rc.RetrievalRefused) as refused:
        c.start_retrieval(near=(0.8, 0.05, -0.05), time_limit_s=10.0)
    assert "prior" in refused.value.reason
    assert "radius" in refused.value.reason
    with pytest.raises(rc.RetrievalRefused) as refused:
        c.retrieve(prior={"regions": []}, timeout=30.0)
    assert "prior" in refused.value.reason
    # Nothing started: the planner is still on the last task.
    assert c.planner_state().terminal or c.planner_state().phase == "idle"


def test_cancel_with_no_task_running_is_refused(system):
    """Cancelling a running task is tested on a cell of its own
    (test_retrieve_cli.py): here a robot that earlier tests left holding
    the retrieved target cannot start another task."""
    c = system.client
    if c.planner_state().phase != "idle":
        c.wait_done(timeout=RETRIEVAL_TIMEOUT)
    with pytest.raises(rc.RetrievalRefused) as idle:
        c.cancel()
    assert "no task is running" in idle.value.reason
    with pytest.raises(rc.RetrievalRefused):
        c.cancel(task_id="task-that-does-not-run")
