"""`rummage retrieve` against real processes: it believes only the planner's
own state, and a lost task planner ends the wait with a reason."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import pytest

import rummage_client
from procs import Launcher, free_port, rummage_bin, unique_cell

pytestmark = pytest.mark.system


def _start_slow_cell(tmp_path, launcher, port, cell):
    """Every service as its own process, one worker, with real-time
    execution (a task lasts long enough to be interfered with); returns the
    task planner's process and a connected client."""
    config = tmp_path / "slow.toml"
    config.write_text("[robot_driver]\ntime_scale = 1.0\n")
    launcher.router(port)
    launcher.service("robot-driver", port, cell, "--objects", "6", "--seed", "1", "--config", str(config))
    launcher.service("perception", port, cell)
    launcher.service("mapping", port, cell)
    planner = launcher.service("task-planner", port, cell)
    launcher.service("motion-planner", port, cell, "--worker-id", "w0")
    client = rummage_client.connect(f"tcp/127.0.0.1:{port}", cell=cell, timeout=5.0)
    client.wait_ready(timeout=60.0, workers=1)
    return planner, client


def test_retrieve_ignores_a_spoofed_end_and_reports_a_lost_planner(tmp_path):
    port, cell = free_port(), unique_cell("retrieve")
    launcher = Launcher(tmp_path / "logs")
    client = None
    retrieve = None
    try:
        planner, client = _start_slow_cell(tmp_path, launcher, port, cell)
        retrieve = subprocess.Popen(
            [rummage_bin(), "retrieve", "target", "--connect", f"tcp/127.0.0.1:{port}", "--cell", cell],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 60
        task_id = None
        while time.monotonic() < deadline and task_id is None:
            state = client.planner_state()
            if state.task_id and state.phase not in ("Idle",):
                task_id = state.task_id
            time.sleep(0.2)
        assert task_id, "the task did not start"
        # Anyone can publish on task/events: an end the planner's state
        # does not confirm is not believed.
        spoof = {"task_id": task_id, "seq": 999, "phase": "Succeeded", "iteration": 1, "message": "spoofed"}
        client.session.put(f"rummage/{cell}/task/events", json.dumps(spoof))
        time.sleep(3.0)
        assert retrieve.poll() is None, "retrieve believed a spoofed end event:\n" + retrieve.stderr.read()
        # kill -9 of the task planner: the task is lost, and retrieve says so.
        planner.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        _, err = retrieve.communicate(timeout=30)
        assert retrieve.returncode != 0, err
        assert "the task planner went away" in err, err
        assert time.monotonic() - t0 < 15, err
    finally:
        if retrieve is not None and retrieve.poll() is None:
            retrieve.kill()
        if client is not None:
            client.close()
        launcher.stop_all()


def _wait_for_an_action(client, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = client.planner_state()
        if st.actions and not st.terminal:
            return st
        time.sleep(0.1)
    raise AssertionError("no action started")


def test_ctrl_c_retrieve_cancel_and_client_cancel_stop_the_task_with_the_gripper_empty(tmp_path):
    port, cell = free_port(), unique_cell("cancel")
    launcher = Launcher(tmp_path / "logs")
    client = None
    procs = []
    ep = f"tcp/127.0.0.1:{port}"
    try:
        _, client = _start_slow_cell(tmp_path, launcher, port, cell)
        cancel = [rummage_bin(), "retrieve", "--cancel", "--connect", ep, "--cell", cell]

        idle = subprocess.run(cancel, capture_output=True, text=True, timeout=30)
        assert idle.returncode != 0 and "no task is running" in idle.stderr, idle.stderr

        # Ctrl-C while following a retrieval cancels it and waits for its end.
        retrieve = subprocess.Popen(
            [rummage_bin(), "retrieve", "target", "--algorithm", "random", "--connect", ep, "--cell", cell],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        procs.append(retrieve)
        _wait_for_an_action(client)
        retrieve.send_signal(signal.SIGINT)
        _, err = retrieve.communicate(timeout=90)
        assert retrieve.returncode != 0, err
        assert "cancelling after its current action" in err, err
        st = client.planner_state()
        assert st.phase == "failed" and st.failure == "cancelled", st.failure
        kinds = [a.kind for a in st.actions if a.outcome == "executed"]
        assert not kinds or kinds[-1] not in ("pick", "move_out_of_view"), kinds

        # `rummage retrieve --cancel` stops a task another client started.
        task_id = client.start_retrieval(algorithm="random", seed=2)
        _wait_for_an_action(client)
        done = subprocess.run(cancel, capture_output=True, text=True, timeout=90)
        assert done.returncode == 0, done.stderr
        assert f"task {task_id}: cancelling" in done.stderr, done.stderr
        st = client.wait_done(timeout=30.0, task_id=task_id)
        assert st.failure == "cancelled", st.failure

        # The Python client's cancel, of this task only.
        task_id = client.start_retrieval(algorithm="random", seed=3)
        _wait_for_an_action(client)
        with pytest.raises(rummage_client.RetrievalRefused) as other:
            client.cancel(task_id="task-that-does-not-run")
        assert "is not running" in other.value.reason
        assert client.cancel(task_id=task_id) == task_id
        st = client.wait_done(timeout=60.0, task_id=task_id)
        assert st.phase == "failed" and st.failure == "cancelled", st.failure
        kinds = [a.kind for a in st.actions if a.outcome == "executed"]
        assert not kinds or kinds[-1] not in ("pick", "move_out_of_view"), kinds
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        if client is not None:
            client.close()
        launcher.stop_all()
