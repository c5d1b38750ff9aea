"""The sensor bridge: codec unit tests, and image files → perception + mapping over a real router."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rummage_client as rc
from rummage_client import codec
from rummage_client.bridge import (
    CameraIntrinsics,
    Pose,
    RgbdFrame,
    decode_rgbd_frame,
    encode_rgbd_frame,
    frame_from_files,
    read_color_png,
    read_depth_png,
    write_color_png,
    write_depth_png,
)
from procs import Launcher, free_port, unique_cell

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# -- codec unit tests (no processes) -------------------------------------


@pytest.mark.parametrize(
    "value,encoded",
    [
        (0, b"\x00"),
        (250, b"\xfa"),
        (251, b"\xfb\xfb\x00"),
        (1000, b"\xfb\xe8\x03"),
        (65535, b"\xfb\xff\xff"),
        (65536, b"\xfc\x00\x00\x01\x00"),
        (2**32 - 1, b"\xfc\xff\xff\xff\xff"),
        (2**32, b"\xfd" + struct.pack("<Q", 2**32)),
    ],
)
def test_varint_matches_bincode_standard(value, encoded):
    w = codec.Writer()
    w.varint(value)
    assert w.getvalue() == encoded
    assert codec.Reader(encoded).varint() == value


def small_frame(unit="mm", color=True, seg=True) -> RgbdFrame:
    k = CameraIntrinsics(3, 2, 100.0, 101.0, 1.5, 1.0)
    depth = [0, 250, 251, 1000, 65535, 7] if unit == "mm" else [0.5, float("nan"), 1.0, 2.0, 0.25, 3.0]
    return RgbdFrame(
        camera="cam",
        seq=300,
        stamp_ns=1_700_000_000_000_000_000,
        intrinsics=k,
        camera_pose=Pose((0.1, -0.2, 1.5), (0.0, 0.0, 0.0, 1.0)),
        depth=depth,
        depth_unit=unit,
        color=bytes(range(18)) if color else None,
        segmentation=[0, 1, 2, 16, 300, 70000] if seg else None,
    )


def test_rgbd_frame_layout_by_hand():
    f = small_frame(color=False, seg=False)
    b = encode_rgbd_frame(f)
    assert b[:4] == b"RMG1"
    assert struct.unpack("<HHI", b[4:12]) == (codec.SCHEMA_VERSION, 1, len(b) - 12)
    p = b[12:]
    expected = (
        b"\x03cam"  # camera
        + b"\xfb\x2c\x01"  # seq 300
        + b"\xfd" + struct.pack("<Q", 1_700_000_000_000_000_000)  # stamp_ns
        + b"\x03\x02"  # width, height
        + struct.pack("<4d", 100.0, 101.0, 1.5, 1.0)
        + struct.pack("<3d", 0.1, -0.2, 1.5)
        + struct.pack("<4d", 0.0, 0.0, 0.0, 1.0)
        + b"\x00"  # Depth::Millimetres
        + b"\x06" + b"\x00\xfa\xfb\xfb\x00\xfb\xe8\x03\xfb\xff\xff\x07"
        + b"\x00"  # color: None
        + b"\x00"  # segmentation: None
    )
    assert p == expected


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_rgbd_frame_round_trip(unit):
    f = small_frame(unit)
    g = decode_rgbd_frame(encode_rgbd_frame(f))
    assert (g.camera, g.seq, g.stamp_ns, g.intrinsics, g.camera_pose) == (
        f.camera, f.seq, f.stamp_ns, f.intrinsics, f.camera_pose,
    )
    assert g.depth_unit == unit and g.color == f.color and g.segmentation == f.segmentation
    if unit == "mm":
        assert g.depth == f.depth
    else:
        assert [d for d in g.depth if not math.isnan(d)] == [d for d in f.depth if not math.isnan(d)]


def test_decoder_rejects_bad_bytes():
    good = encode_rgbd_frame(small_frame())
    for bad in (good[:5], b"XXXX" + good[4:], good[:-1], good + b"\x00", good[:6] + b"\x02\x00" + good[8:]):
        with pytest.raises(codec.CodecError):
            decode_rgbd_frame(bad)


def test_frame_validation():
    f = small_frame()
    f.depth = f.depth[:-1]
    with pytest.raises(ValueError):
        f.validate()
    f = small_frame()
    f.camera_pose = Pose((0, 0, 0), (0.0, 0.0, 0.0, 2.0))
    with pytest.raises(ValueError):
        f.validate()


def test_png_round_trip(tmp_path):
    depth = [0, 1, 65535, 900, 1200, 42]
    rgb = bytes(range(18))
    write_depth_png(str(tmp_path / "d.png"), 3, 2, depth)
    write_color_png(str(tmp_path / "c.png"), 3, 2, rgb)
    assert read_depth_png(str(tmp_path / "d.png")) == (3, 2, depth)
    assert read_color_png(str(tmp_path / "c.png")) == (3, 2, rgb)
    # An 8-bit image is not a depth image.
    with pytest.raises(ValueError):
        read_depth_png(str(tmp_path / "c.png"))


# -- a synthetic view: the table plane plus one box ------------------------

TABLE_Z = 0.90
TABLE_XY = ((0.62, 1.12), (-0.40, 0.40))
TABLE_RGB = (150, 120, 90)


def rotation(q):
    x, y, z, w = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def look_at_optical(eye, target):
    """Pose of an optical frame (z forward, x right, y down) at ``eye`` looking at ``target``."""
    def norm(v):
        n = math.sqrt(sum(c * c for c in v))
        return [c / n for c in v]

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    z = norm([t - e for t, e in zip(target, eye)])
    x = norm(cross(z, [0.0, 0.0, 1.0]))
    y = cross(z, x)
    m = [[x[i], y[i], z[i]] for i in range(3)]  # columns x, y, z
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)
    return Pose(tuple(eye), q)


def test_look_at_optical():
    pose = look_at_optical((0.33, -0.04, 1.25), (0.87, 0.0, 0.90))
    R = rotation(pose.orientation)
    z = [R[i][2] for i in range(3)]
    d = [0.54, 0.04, -0.35]
    n = math.sqrt(sum(c * c for c in d))
    assert all(abs(a - b / n) < 1e-9 for a, b in zip(z, d))
    assert R[2][1] < 0  # image y points down


def render(k: CameraIntrinsics, pose: Pose, box_min, box_max, box_rgb, far=1.2):
    """Depth (mm, along the optical axis) and rgb8 of the table top and an axis-aligned box."""
    R = rotation(pose.orientation)
    o = pose.position
    depth, rgb = [], bytearray()
    for v in range(k.height):
        for u in range(k.width):
            d = ((u + 0.5 - k.cx) / k.fx, (v + 0.5 - k.cy) / k.fy, 1.0)
            wd = [sum(R[i][j] * d[j] for j in range(3)) for i in range(3)]
            best, colour = math.inf, (0, 0, 0)
            if wd[2] < -1e-9:
                t = (TABLE_Z - o[2]) / wd[2]
                x, y = o[0] + t * wd[0], o[1] + t * wd[1]
                if TABLE_XY[0][0] <= x <= TABLE_XY[0][1] and TABLE_XY[1][0] <= y <= TABLE_XY[1][1]:
                    best, colour = t, TABLE_RGB
            t0, t1 = -math.inf, math.inf
            for i in range(3):
                if abs(wd[i]) < 1e-12:
                    if not box_min[i] <= o[i] <= box_max[i]:
                        t0 = math.inf
                    continue
                a, b = (box_min[i] - o[i]) / wd[i], (box_max[i] - o[i]) / wd[i]
                t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
            if t0 <= t1 and 0 < t0 < best:
                best, colour = t0, box_rgb
            if best <= far:
                depth.append(int(round(best * 1000)))
                rgb += bytes(colour)
            else:
                depth.append(0)
                rgb += b"\x00\x00\x00"
    return depth, bytes(rgb)


@pytest.fixture(scope="module")
def synthetic_view(tmp_path_factory):
    """Image files (depth.png, color.png, camera.json) and a model library of a table plus one cube."""
    d = tmp_path_factory.mktemp("view")
    # A model library of our own (JSON ModelLibrary): the target and one cube.
    models = [
        {"id": 1, "name": "target", "shape": {"box": {"size": [0.03, 0.03, 0.06]}}, "color": [220, 30, 30]},
        {"id": 2, "name": "cube", "shape": {"box": {"size": [0.05, 0.05, 0.05]}}, "color": [40, 160, 60]},
    ]
    (d / "library.json").write_text(json.dumps({"models": models}))
    # The camera is fixed here (the paper's viewpoint, 320 × 240, 90° horizontal
    # field of view).
    k = CameraIntrinsics(320, 240, 160.0, 160.0, 160.0, 120.0)
    pose = look_at_optical((0.33, -0.04, 1.25), (0.87, 0.0, 0.90))
    box_model = models[1]
    sx, sy, sz = box_model["shape"]["box"]["size"]
    centre = (0.87, 0.0, TABLE_Z + sz / 2)
    bmin = tuple(c - s / 2 for c, s in zip(centre, (sx, sy, sz)))
    bmax = tuple(c + s / 2 for c, s in zip(centre, (sx, sy, sz)))
    depth, rgb = render(k, pose, bmin, bmax, tuple(box_model["color"]))
    write_depth_png(str(d / "depth.png"), k.width, k.height, depth)
    write_color_png(str(d / "color.png"), k.width, k.height, rgb)
    (d / "camera.json").write_text(json.dumps({
        "camera": "bridgecam",
        "intrinsics": k.__dict__,
        "pose": {"position": list(pose.position), "orientation": list(pose.orientation)},
    }))
    return d, depth, k


def test_frame_from_files(synthetic_view):
    d, depth, k = synthetic_view
    f = frame_from_files(str(d / "depth.png"), str(d / "camera.json"), str(d / "color.png"))
    assert f.camera == "bridgecam"
    assert f.depth == depth and len(f.color) == 3 * k.pixel_count
    valid = sum(1 for v in f.depth if v)
    assert valid > k.pixel_count // 5, "the table should fill much of the view"
    table_pixels = sum(1 for i in range(k.pixel_count) if f.color[3 * i : 3 * i + 3] == bytes(TABLE_RGB))
    assert 0 < table_pixels < valid, "both the table and the box are in view"
    assert decode_rgbd_frame(encode_rgbd_frame(f)).depth == depth


@pytest.mark.system
def test_bridge_frames_reach_perception_and_mapping(synthetic_view, tmp_path):
    """examples/sensor_bridge.py publishes the files; perception and mapping consume them."""
    d, _depth, _k = synthetic_view
    port, cell = free_port(), unique_cell("bridge")
    cfg = tmp_path / "rummage.toml"
    lib = json.dumps(str(d / "library.json"))
    cfg.write_text(f"[perception]\nlibrary_file = {lib}\n\n[mapping]\nlibrary_file = {lib}\n")
    launcher = Launcher(tmp_path / "logs")
    try:
        launcher.router(port)
        launcher.service("perception", port, cell, "--config", str(cfg))
        launcher.service("mapping", port, cell, "--config", str(cfg))
        with rc.connect(f"tcp/127.0.0.1:{port}", cell=cell) as c:
            # Before any frame both services answer, with errors ("no frame / map yet").
            deadline = time.monotonic() + 30
            for ask in (lambda: c.query(c.keys.objects, timeout=2.0), lambda: c.map_summary(timeout=2.0)):
                while True:
                    launcher.check_alive()
                    try:
                        ask()
                        pytest.fail("a service answered before any frame")
                    except rc.RemoteError:
                        break
                    except rc.NoReply:
                        assert time.monotonic() < deadline, launcher.logs()
                        time.sleep(0.2)

            out = subprocess.run(
                [sys.executable, str(EXAMPLES / "sensor_bridge.py"),
                 "--connect", f"tcp/127.0.0.1:{port}", "--cell", cell,
                 "--depth", str(d / "depth.png"), "--color", str(d / "color.png"),
                 "--camera-info", str(d / "camera.json"), "--count", "3", "--rate", "4"],
                capture_output=True, text=True, timeout=60,
            )
            assert out.returncode == 0, out.stderr
            assert f"rummage/{cell}/sensor/bridgecam/rgbd" in out.stdout

            deadline = time.monotonic() + 30
            summary = None
            while time.monotonic() < deadline:
                try:
                    summary = c.map_summary(timeout=2.0)
                    if summary["frame_seq"] >= 1:
                        break
                except rc.RemoteError:
                    pass
                time.sleep(0.2)
            assert summary is not None, "mapping never built a map from the bridged frames\n" + launcher.logs()
            assert summary["version"] >= 1
            assert summary["occupied"] > 0 and summary["free"] > 0
            # Perception recognised the box: mapping reports its volumes.
            assert any(v["occupied"] > 0 for v in summary["volumes"]), summary["volumes"]
            objs = c.query(c.keys.objects, timeout=5.0).payload.to_bytes()
            codec.open_envelope(objs, codec.MessageKind.PERCEIVED_OBJECTS)
            launcher.check_alive()
            assert "frame rejected" not in (launcher.logs(200))
    finally:
        launcher.stop_all()
        print(launcher.logs())
