from __future__ import annotations

import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rummage_client  # noqa: E402
from procs import Launcher, free_port, unique_cell  # noqa: E402

WORKERS = 2


def _sigterm(signum, frame):  # pragma: no cover - only on external termination
    raise KeyboardInterrupt(f"signal {signum}")


def pytest_configure(config):
    # `timeout` (run_tests.sh) sends SIGTERM: turn it into an interrupt so that
    # fixture finalizers still stop every started process.
    signal.signal(signal.SIGTERM, _sigterm)


@dataclass
class System:
    port: int
    cell: str
    launcher: Launcher
    client: rummage_client.Client

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory) -> Iterator[System]:
    """A real system: a router and every service as its own process (two motion planners)."""
    port = free_port()
    cell = unique_cell()
    launcher = Launcher(tmp_path_factory.mktemp("system-logs"))
    client = None
    try:
        launcher.router(port)
        launcher.service("robot-driver", port, cell, "--objects", "6", "--seed", "1")
        launcher.service("perception", port, cell)
        launcher.service("mapping", port, cell)
        launcher.service("task-planner", port, cell)
        for i in range(WORKERS):
            launcher.service("motion-planner", port, cell, "--worker-id", f"w{i}", name=f"motion-planner-{i}")
        client = rummage_client.connect(f"tcp/127.0.0.1:{port}", cell=cell, timeout=5.0)
        try:
            client.wait_ready(timeout=60.0, workers=WORKERS)
        except rummage_client.WaitTimeout as e:
            raise AssertionError(f"{e}\n{launcher.logs()}") from None
        launcher.check_alive()
        yield System(port, cell, launcher, client)
    finally:
        if client is not None:
            client.close()
        launcher.stop_all()
        print(launcher.logs(8))
