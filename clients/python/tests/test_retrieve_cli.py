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


def test_retrieve_ignores_a_spoofed_end_and_reports_a_lost_planner(tmp_path):
    port, cell = free_port(), unique_cell("retrieve")
    config = tmp_path / "slow.toml"
    # Real-time execution: the task lasts long enough to be interfered with.
    config.write_text("[robot_driver]\ntime_scale = 1.0\n")
    launcher = Launcher(tmp_path / "logs")
    client = None
    retrieve = None
    try:
        launcher.router(port)
        launcher.service("robot-driver", port, cell, "--objects", "6", "--seed", "1", "--config", str(config))
        launcher.service("perception", port, cell)
        launcher.service("mapping", port, cell)
        planner = launcher.service("task-planner", port, cell)
        launcher.service("motion-planner", port, cell, "--worker-id", "w0")
        client = rummage_client.connect(f"tcp/127.0.0.1:{port}", cell=cell, timeout=5.0)
        client.wait_ready(timeout=60.0, workers=1)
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
