"""Starting and stopping real rummage processes for the tests (loopback only)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Dict, List, Optional, Sequence

REPO = Path(__file__).resolve().parents[3]


def rummage_bin() -> str:
    """``$RUMMAGE_BIN``, else ``<repo>/target/release/rummage``."""
    b = os.environ.get("RUMMAGE_BIN") or str(REPO / "target" / "release" / "rummage")
    if not (os.path.isfile(b) and os.access(b, os.X_OK)):
        raise RuntimeError(
            f"rummage binary not found at {b}: run `cargo build --release` or set RUMMAGE_BIN"
        )
    return b


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def unique_cell(prefix: str = "pytest") -> str:
    return f"{prefix}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def wait_port(port: int, timeout: float, proc: Optional[subprocess.Popen] = None) -> None:
    """Waits until something accepts TCP connections on 127.0.0.1:port."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode} before listening on {port}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"nothing listening on 127.0.0.1:{port} after {timeout} s")


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Linux: the child gets SIGTERM if the test process dies (no orphans after a hard kill)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def popen(argv: Sequence[str], log: Path, env: Optional[Dict[str, str]] = None) -> subprocess.Popen:
    """Starts ``argv`` with stdout+stderr in ``log``; the child dies with this process."""
    f = open(log, "wb")
    try:
        return subprocess.Popen(
            list(argv), stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT, env=env,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )
    finally:
        f.close()


def stop_process(p: subprocess.Popen, grace: float = 8.0) -> None:
    """SIGTERM, wait up to ``grace`` seconds, then SIGKILL (this process only)."""
    if p.poll() is not None:
        return
    try:
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=5)
    except ProcessLookupError:
        pass


class Launcher:
    """Starts processes with their output in log files; :meth:`stop_all` ends them, newest first."""

    def __init__(self, log_dir: Path, env: Optional[Dict[str, str]] = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: List[tuple] = []
        self.env = dict(os.environ)
        self.env.setdefault("RUST_LOG", "info,zenoh=warn")
        self.env.setdefault("NO_COLOR", "1")
        if env:
            self.env.update(env)

    def start(self, name: str, argv: Sequence[str]) -> subprocess.Popen:
        log = self.log_dir / f"{len(self.procs):02d}-{name}.log"
        p = popen(argv, log, self.env)
        self.procs.append((name, p, log))
        return p

    def router(self, port: int) -> subprocess.Popen:
        p = self.start("router", [rummage_bin(), "router", "--listen", f"tcp/127.0.0.1:{port}"])
        wait_port(port, 20.0, p)
        return p

    def service(self, service: str, port: int, cell: str, *extra: str, name: Optional[str] = None) -> subprocess.Popen:
        argv = [rummage_bin(), "serve", service, "--connect", f"tcp/127.0.0.1:{port}", "--cell", cell, *extra]
        return self.start(name or service, argv)

    def check_alive(self) -> None:
        dead = [(n, p.returncode, log) for n, p, log in self.procs if p.poll() is not None]
        if dead:
            raise AssertionError(
                "processes exited early: "
                + "; ".join(f"{n} (code {c}): {tail(log)}" for n, c, log in dead)
            )

    def stop_all(self) -> None:
        for _name, p, _log in reversed(self.procs):
            stop_process(p)

    def logs(self, lines: int = 15) -> str:
        return "\n".join(f"--- {n} ({log.name})\n{tail(log, lines)}" for n, _p, log in self.procs)


def tail(path: Path, lines: int = 15) -> str:
    try:
        data = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return "(no log)"
    return "\n".join(data[-lines:])
