"""The deployment files: systemd units, Zenoh json5 configurations, rummage.toml."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest
import zenoh

import rummage_client as rc
from procs import REPO, Launcher, free_port, rummage_bin, unique_cell

DEPLOY = REPO / "deploy"


def test_systemd_units_verify(tmp_path):
    exe = shutil.which("systemd-analyze")
    if exe is None:
        pytest.skip("systemd-analyze not installed")
    units = []
    for src, name in [
        ("rummage-router.service", "rummage-router.service"),
        ("rummage@.service", "rummage@perception.service"),
        ("rummage-motion-planner@.service", "rummage-motion-planner@host-mp0.service"),
    ]:
        text = (DEPLOY / "systemd" / src).read_text()
        assert "Restart=on-failure" in text and "RUST_LOG=info,zenoh=warn" in text
        # verify checks that ExecStart's binary exists: point it at the built one.
        (tmp_path / name).write_text(text.replace("/usr/local/bin/rummage", rummage_bin()))
        units.append(str(tmp_path / name))
    out = subprocess.run([exe, "verify", *units], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "rummage" not in out.stderr, out.stderr


def test_zenoh_json5_files_parse():
    r = zenoh.Config.from_file(str(DEPLOY / "zenoh-router.json5"))
    assert r.get_json("mode") == '"router"'
    assert r.get_json("scouting/multicast/enabled") == "false"
    c = zenoh.Config.from_file(str(DEPLOY / "zenoh-client.json5"))
    assert c.get_json("mode") == '"client"'
    assert c.get_json("scouting/multicast/enabled") == "false"


@pytest.mark.system
def test_router_and_service_with_the_json5_files(tmp_path):
    """A service with bus.zenoh_config = zenoh-client.json5 started *before* the router waits for it;
    the router runs with zenoh-router.json5; the Python client uses zenoh-client.json5 too."""
    port, cell = free_port(), unique_cell("json5")
    cfg = tmp_path / "rummage.toml"
    # deploy/rummage.toml with bus.zenoh_config enabled.
    text = (DEPLOY / "rummage.toml").read_text().replace(
        '# zenoh_config = "/etc/rummage/zenoh-client.json5"',
        f'zenoh_config = "{DEPLOY / "zenoh-client.json5"}"',
    )
    assert "zenoh_config = " in text
    cfg.write_text(text)
    launcher = Launcher(tmp_path / "logs")
    try:
        drv = launcher.service("robot-driver", port, cell, "--config", str(cfg))
        tp = launcher.service("task-planner", port, cell, "--config", str(cfg))
        time.sleep(2.0)
        assert drv.poll() is None and tp.poll() is None, "services gave up before the router started\n" + launcher.logs()
        launcher.start("router", [rummage_bin(), "router", "--listen", f"tcp/127.0.0.1:{port}",
                                  "--zenoh-config", str(DEPLOY / "zenoh-router.json5")])
        with rc.connect(f"tcp/127.0.0.1:{port}", cell=cell, zenoh_config=str(DEPLOY / "zenoh-client.json5")) as c:
            try:
                st = c.wait_ready(timeout=45.0)
            except rc.WaitTimeout as e:
                pytest.fail(f"{e}\n{launcher.logs()}")
            assert st.phase == "idle"
            # rummage.toml's overrides are in force.
            stats = c.robot_stats()
            assert isinstance(stats, dict)
            frame = c.capture("camera0", timeout=10.0)
            assert frame.intrinsics.width > 0
        launcher.check_alive()
    finally:
        launcher.stop_all()
        print(launcher.logs())


@pytest.mark.system
def test_ros2_camera_doc_config_is_accepted(tmp_path):
    """The `[perception.ros2]` example of deploy/ros2-camera.md loads, and perception starts with it."""
    doc = (DEPLOY / "ros2-camera.md").read_text()
    block = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    assert "[perception.ros2]" in block and "depth_key" in block and "info_key" in block
    scene = tmp_path / "scene.json"
    subprocess.run([rummage_bin(), "scene", "generate", "--objects", "4", "--seed", "2", "--out", str(scene)],
                   check=True, timeout=60, capture_output=True)
    import json

    (tmp_path / "library.json").write_text(json.dumps({"models": json.loads(scene.read_text())["models"]}))
    cfg = tmp_path / "rummage.toml"
    cfg.write_text(block.replace("/etc/rummage/library.json", str(tmp_path / "library.json")))
    port, cell = free_port(), unique_cell("ros2doc")
    launcher = Launcher(tmp_path / "logs")
    try:
        launcher.router(port)
        launcher.service("perception", port, cell, "--config", str(cfg))
        with rc.connect(f"tcp/127.0.0.1:{port}", cell=cell) as c:
            deadline = time.monotonic() + 30
            while True:
                launcher.check_alive()
                try:
                    c.query(c.keys.objects, timeout=2.0)
                    break
                except rc.RemoteError:  # "no frame processed yet": perception is up
                    break
                except rc.NoReply:
                    assert time.monotonic() < deadline, launcher.logs()
                    time.sleep(0.2)
    finally:
        launcher.stop_all()
        print(launcher.logs())
