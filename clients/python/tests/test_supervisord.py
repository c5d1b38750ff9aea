"""deploy/supervisord.conf + deploy/rummage.toml: the whole system under supervisor."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import pytest

import rummage_client as rc
from procs import REPO, free_port, popen, rummage_bin, stop_process, tail, unique_cell

pytestmark = pytest.mark.system

DEPLOY = REPO / "deploy"
PROGRAMS = {
    "router", "robot-driver", "perception", "mapping", "task-planner",
    "motion-planner:motion-planner-0", "motion-planner:motion-planner-1",
}


def supervisor_cmd(name: str) -> list:
    """`supervisord` / `supervisorctl` of this Python (pip install supervisor)."""
    exe = shutil.which(name, path=os.path.dirname(sys.executable)) or shutil.which(name)
    if exe:
        return [exe]
    return [sys.executable, "-m", f"supervisor.{name}"]


@pytest.fixture
def supervised(tmp_path):
    pytest.importorskip("supervisor", reason="pip install supervisor (run_tests.sh installs it)")
    port, cell = free_port(), unique_cell("supervisord")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    env = dict(os.environ)
    env.update(
        RUMMAGE_BIN=rummage_bin(),
        RUMMAGE_CONFIG=str(DEPLOY / "rummage.toml"),
        RUMMAGE_LISTEN=f"tcp/127.0.0.1:{port}",
        RUMMAGE_CONNECT=f"tcp/127.0.0.1:{port}",
        RUMMAGE_CELL=cell,
        RUMMAGE_RUN_DIR=str(run_dir),
    )
    conf = str(DEPLOY / "supervisord.conf")
    ctl = supervisor_cmd("supervisorctl") + ["-c", conf]
    sup = popen(supervisor_cmd("supervisord") + ["-n", "-c", conf], run_dir / "supervisord.stdout", env)

    def status() -> dict:
        out = subprocess.run(ctl + ["status"], env=env, capture_output=True, text=True, timeout=20)
        states = {}
        for line in out.stdout.splitlines():
            parts = line.split()
            if len(parts) >= 2:
                states[parts[0]] = parts[1]
        return states

    def logs() -> str:
        return "\n".join(f"--- {p.name}\n{tail(p, 10)}" for p in sorted(run_dir.glob("*.log")))

    try:
        deadline = time.monotonic() + 60
        states: dict = {}
        while time.monotonic() < deadline:
            assert sup.poll() is None, f"supervisord exited with {sup.returncode}\n" + tail(run_dir / "supervisord.stdout")
            states = status()
            if set(states) >= PROGRAMS and all(states[p] == "RUNNING" for p in PROGRAMS):
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"not all programs RUNNING: {states}\n{logs()}")
        yield env, port, cell, status, logs
        # Orderly shutdown through supervisorctl; supervisord then exits.
        subprocess.run(ctl + ["shutdown"], env=env, capture_output=True, timeout=60)
        sup.wait(timeout=60)
    finally:
        stop_process(sup, grace=30)
        print(logs())


def test_retrieval_under_supervisord(supervised):
    env, port, cell, status, logs = supervised
    with rc.connect(f"tcp/127.0.0.1:{port}", cell=cell) as c:
        try:
            st = c.wait_ready(timeout=60.0, workers=2)
        except rc.WaitTimeout as e:
            pytest.fail(f"{e}\n{logs()}")
        assert st.phase == "idle"
        host_workers = c.workers()
        assert len(host_workers) == 2 and all("-mp" in w for w in host_workers), host_workers

        phases = []
        with c.events() as events:
            task_id = c.start_retrieval(time_limit_s=30.0)
            deadline = time.monotonic() + 240
            final = None
            while final is None:
                assert time.monotonic() < deadline, f"no terminal phase; saw {phases}\n{logs()}"
                # The client reads the state while the task runs.
                s = c.planner_state()
                phases.append(s.phase)
                try:
                    ev = events.next(timeout=0.2)
                    if ev.task_id == task_id and ev.terminal:
                        final = ev
                except rc.WaitTimeout:
                    pass
        st = c.wait_done(timeout=30.0, task_id=task_id)
        assert st.phase in rc.TERMINAL_PHASES
        assert st.phase == "succeeded" or st.failure, st
        assert c.map_summary()["version"] >= 1

    states = status()
    assert all(states.get(p) == "RUNNING" for p in PROGRAMS), states
    # RUST_LOG from supervisord's environment reaches the services: info lines, no debug lines.
    tp = (env["RUMMAGE_RUN_DIR"] + "/task-planner.log")
    text = open(tp, errors="replace").read()
    assert "task planner ready" in text and "DEBUG" not in text
