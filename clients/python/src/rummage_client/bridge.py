"""A sensor bridge: RGB-D frames from image files → ``rummage/<cell>/sensor/<camera>/rgbd``.

Frames are published in the native rummage wire format (the codec envelope
around a bincode ``RgbdFrame``, see :mod:`rummage_client.codec`), exactly
what the simulated camera publishes, so perception treats them alike.

Inputs:

- a 16-bit greyscale PNG of depth along the optical axis in millimetres
  (0 = invalid), the ``16UC1`` convention;
- optionally a colour PNG (RGB, RGBA, grey or palette; converted to ``rgb8``);
- a camera JSON file with the intrinsics and the optical frame's pose in the
  world (robot base) frame::

      {"camera": "camera0",
       "intrinsics": {"width": 320, "height": 240,
                      "fx": 160.0, "fy": 160.0, "cx": 160.0, "cy": 120.0},
       "pose": {"position": [x, y, z], "orientation": [qx, qy, qz, qw]}}

  (a rummage scene file also works: its ``camera`` section is used). The
  optical frame is z forward, x right, y down. rummage puts pixel centres at
  ``u + 0.5``: intrinsics from a ROS ``CameraInfo`` need ``cx + 0.5`` and
  ``cy + 0.5``.

Command line: ``rummage-sensor-bridge --help`` (or ``examples/sensor_bridge.py``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from .codec import BINARY_ENCODING, CodecError, MessageKind, Reader, Writer, envelope, open_envelope, schema

DEPTH_MILLIMETRES = 0
DEPTH_METRES = 1


@dataclass
class CameraIntrinsics:
    """Pinhole intrinsics (pixel centres at ``u + 0.5``)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def pixel_count(self) -> int:
        return self.width * self.height

    def validate(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}×{self.height}")
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"intrinsic {name} is not finite")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError("focal lengths must be positive")

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "CameraIntrinsics":
        try:
            return cls(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]))
        except KeyError as e:
            raise ValueError(f"intrinsics lack field {e}") from None


@dataclass
class Pose:
    """Position (m) and unit quaternion ``[x, y, z, w]``."""

    position: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def validate(self) -> None:
        if len(self.position) != 3 or len(self.orientation) != 4:
            raise ValueError("pose needs 3 position and 4 orientation values")
        if not all(math.isfinite(v) for v in (*self.position, *self.orientation)):
            raise ValueError("pose is not finite")
        n = math.sqrt(sum(q * q for q in self.orientation))
        if abs(n - 1.0) > 1e-3:
            raise ValueError(f"orientation is not a unit quaternion (norm {n:.6f})")

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Pose":
        p = tuple(float(v) for v in d["position"])
        q = tuple(float(v) for v in d["orientation"])
        return cls(p, q)  # type: ignore[arg-type]


@dataclass
class RgbdFrame:
    """``rummage_msgs::sensor::RgbdFrame``; images row-major, pixel (u, v) at ``u + width·v``.

    ``depth`` holds millimetres (ints, 0 = invalid) when ``depth_unit`` is
    ``"mm"`` and metres (floats, non-finite = invalid) when it is ``"m"``.
    """

    camera: str
    seq: int
    stamp_ns: int
    intrinsics: CameraIntrinsics
    camera_pose: Pose
    depth: Sequence[Union[int, float]]
    depth_unit: str = "mm"
    color: Optional[bytes] = None
    segmentation: Optional[Sequence[int]] = None
    extra: Dict[str, Any] = field(default_factory=dict, repr=False)

    def validate(self) -> None:
        """The checks of ``RgbdFrame::validate``, done before publishing."""
        self.intrinsics.validate()
        n = self.intrinsics.pixel_count
        if self.depth_unit not in ("mm", "m"):
            raise ValueError(f"depth_unit must be 'mm' or 'm', got {self.depth_unit!r}")
        if len(self.depth) != n:
            raise ValueError(f"depth image has {len(self.depth)} values, expected {n}")
        if self.color is not None and len(self.color) != 3 * n:
            raise ValueError(f"color image has {len(self.color)} bytes, expected {3 * n}")
        if self.segmentation is not None and len(self.segmentation) != n:
            raise ValueError(f"segmentation has {len(self.segmentation)} values, expected {n}")
        self.camera_pose.validate()


def encode_rgbd_frame(frame: RgbdFrame) -> bytes:
    """The native wire bytes (envelope + bincode) of ``frame``."""
    w = Writer()
    w.string(frame.camera)
    w.varint(frame.seq)
    w.varint(frame.stamp_ns)
    k = frame.intrinsics
    w.varint(k.width)
    w.varint(k.height)
    for v in (k.fx, k.fy, k.cx, k.cy):
        w.f64(v)
    w.f64_array(frame.camera_pose.position, 3)
    w.f64_array(frame.camera_pose.orientation, 4)
    if frame.depth_unit == "mm":
        w.variant(DEPTH_MILLIMETRES)
        w.varint_vec(frame.depth)  # type: ignore[arg-type]
    elif frame.depth_unit == "m":
        w.variant(DEPTH_METRES)
        w.f32_vec(frame.depth)
    else:
        raise CodecError(f"unknown depth unit {frame.depth_unit!r}")
    w.option_tag(frame.color is not None)
    if frame.color is not None:
        w.bytes_vec(bytes(frame.color))
    w.option_tag(frame.segmentation is not None)
    if frame.segmentation is not None:
        w.varint_vec(frame.segmentation)
    return envelope(MessageKind.RGBD_FRAME, w.getvalue())


def decode_rgbd_frame(data: bytes) -> RgbdFrame:
    """Decodes native wire bytes (e.g. the simulator's frames); raises :class:`CodecError`."""
    r = Reader(open_envelope(data, MessageKind.RGBD_FRAME))
    camera = r.string()
    seq = r.varint()
    stamp = r.varint()
    k = CameraIntrinsics(r.varint(), r.varint(), r.f64(), r.f64(), r.f64(), r.f64())
    pose = Pose(r.f64_array(3), r.f64_array(4))  # type: ignore[arg-type]
    variant = r.variant()
    if variant == DEPTH_MILLIMETRES:
        depth: List[Any] = r.varint_vec()
        unit = "mm"
    elif variant == DEPTH_METRES:
        depth = r.f32_vec()
        unit = "m"
    else:
        raise CodecError(f"invalid Depth variant {variant}")
    color = r.bytes_vec() if r.option_tag() else None
    seg = r.varint_vec() if r.option_tag() else None
    if r.remaining():
        raise CodecError(f"{r.remaining()} unexpected trailing bytes")
    return RgbdFrame(camera, seq, stamp, k, pose, depth, unit, color, seg)


# -- image files ----------------------------------------------------------


def _png():
    try:
        import png  # pypng
    except ImportError as e:  # pragma: no cover - dependency of the package
        raise RuntimeError("reading PNG files needs the `pypng` package (pip install pypng)") from e
    return png


def read_depth_png(path: str) -> Tuple[int, int, List[int]]:
    """A 16-bit greyscale PNG (depth in mm) → (width, height, row-major values)."""
    png = _png()
    w, h, rows, info = png.Reader(filename=path).read()
    if not info.get("greyscale") or info.get("alpha") or info.get("bitdepth") != 16:
        raise ValueError(
            f"{path}: depth must be a 16-bit greyscale PNG without alpha (millimetres), got "
            f"bitdepth {info.get('bitdepth')}, greyscale {info.get('greyscale')}, alpha {info.get('alpha')}"
        )
    out: List[int] = []
    for row in rows:
        out.extend(row)
    return w, h, out


def read_color_png(path: str) -> Tuple[int, int, bytes]:
    """A colour PNG (any pypng-readable type) → (width, height, ``rgb8`` bytes)."""
    png = _png()
    w, h, rows, _info = png.Reader(filename=path).asRGBA8()
    out = bytearray()
    for row in rows:
        b = bytes(row)
        # drop every 4th byte (alpha)
        for i in range(0, len(b), 4):
            out += b[i : i + 3]
    return w, h, bytes(out)


def write_depth_png(path: str, width: int, height: int, depth_mm: Sequence[int]) -> None:
    """Writes row-major millimetre depths as a 16-bit greyscale PNG."""
    png = _png()
    if len(depth_mm) != width * height:
        raise ValueError("depth has the wrong number of values")
    rows = [depth_mm[v * width : (v + 1) * width] for v in range(height)]
    with open(path, "wb") as f:
        png.Writer(width, height, greyscale=True, bitdepth=16).write(f, rows)


def write_color_png(path: str, width: int, height: int, rgb: bytes) -> None:
    """Writes ``rgb8`` bytes as an 8-bit RGB PNG."""
    png = _png()
    if len(rgb) != 3 * width * height:
        raise ValueError("colour has the wrong number of bytes")
    rows = [rgb[3 * v * width : 3 * (v + 1) * width] for v in range(height)]
    with open(path, "wb") as f:
        png.Writer(width, height, greyscale=False, bitdepth=8).write(f, rows)


def read_camera_json(path: str) -> Tuple[Optional[str], CameraIntrinsics, Pose]:
    """Camera name (if given), intrinsics and optical-frame pose from a JSON file.

    Accepts ``{"camera": NAME, "intrinsics": {…}, "pose": {…}}`` or a rummage
    scene file (its ``camera`` section: ``name``, ``intrinsics``, ``pose``).
    """
    with open(path, encoding="utf-8") as f:
        d = json.load(f)
    if isinstance(d.get("camera"), dict):  # a scene file
        d = dict(d["camera"], camera=d["camera"].get("name"))
    try:
        k = CameraIntrinsics.from_json(d["intrinsics"])
        pose = Pose.from_json(d["pose"])
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path}: needs `intrinsics` {{width, height, fx, fy, cx, cy}} and "
                         f"`pose` {{position, orientation}}: {e}") from None
    name = d.get("camera")
    return (str(name) if name else None), k, pose


def frame_from_files(
    depth_png: str,
    camera_json: str,
    color_png: Optional[str] = None,
    camera: Optional[str] = None,
    seq: int = 1,
    stamp_ns: Optional[int] = None,
) -> RgbdFrame:
    """Builds a validated frame from a depth PNG, an optional colour PNG and a camera JSON."""
    name, k, pose = read_camera_json(camera_json)
    w, h, depth = read_depth_png(depth_png)
    if (w, h) != (k.width, k.height):
        raise ValueError(f"{depth_png} is {w}×{h}, the intrinsics say {k.width}×{k.height}")
    color = None
    if color_png:
        cw, ch, color = read_color_png(color_png)
        if (cw, ch) != (w, h):
            raise ValueError(f"{color_png} is {cw}×{ch}, the depth image {w}×{h}")
    frame = RgbdFrame(
        camera=camera or name or "camera0",
        seq=seq,
        stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns,
        intrinsics=k,
        camera_pose=pose,
        depth=depth,
        depth_unit="mm",
        color=color,
    )
    frame.validate()
    return frame


# -- publishing -------------------------------------------------------------


class SensorBridge:
    """Publishes frames of one camera on ``rummage/<cell>/sensor/<camera>/rgbd``.

    ``session`` is a ``zenoh.Session`` or a :class:`rummage_client.Client`.
    """

    def __init__(self, session: Any, camera: str = "camera0", cell: Optional[str] = None) -> None:
        from .client import Client, Keys  # local: keeps the codec importable without zenoh

        import zenoh

        if isinstance(session, Client):
            cell = cell or session.cell
            session = session.session
        self._zenoh = zenoh
        self.session = session
        self.camera = camera
        self.key = Keys(cell or "cell0").rgbd(camera)
        self.encoding = zenoh.Encoding(f"{BINARY_ENCODING};{schema('RgbdFrame')}")
        self.seq = 0
        self.published = 0

    def publish(self, frame: RgbdFrame) -> int:
        """Publishes ``frame`` (its camera is set to the bridge's); returns the bytes sent."""
        frame.camera = self.camera
        frame.validate()
        data = encode_rgbd_frame(frame)
        self.session.put(self.key, data, encoding=self.encoding)
        self.seq = max(self.seq, frame.seq)
        self.published += 1
        return len(data)

    def publish_files(self, depth_png: str, camera_json: str, color_png: Optional[str] = None) -> RgbdFrame:
        """Reads the files and publishes them as the next frame (sequence numbers increase)."""
        frame = frame_from_files(depth_png, camera_json, color_png, camera=self.camera, seq=self.seq + 1)
        self.publish(frame)
        return frame


def main(argv: Optional[Sequence[str]] = None) -> int:
    from .client import DEFAULT_CELL, DEFAULT_ENDPOINT, connect

    p = argparse.ArgumentParser(
        prog="rummage-sensor-bridge",
        description="Publish RGB-D frames from image files on rummage/<cell>/sensor/<camera>/rgbd "
        "in the native rummage wire format.",
    )
    p.add_argument("--connect", default=DEFAULT_ENDPOINT, help="Zenoh router endpoint (default %(default)s)")
    p.add_argument("--cell", default=DEFAULT_CELL, help="work-cell name (default %(default)s)")
    p.add_argument("--camera", default=None, help="camera name (default: from the camera JSON, else camera0)")
    p.add_argument("--depth", required=True, help="16-bit greyscale PNG, depth in millimetres (0 = invalid)")
    p.add_argument("--color", default=None, help="colour PNG (optional)")
    p.add_argument("--camera-info", required=True, help="JSON with intrinsics and pose (or a rummage scene file)")
    p.add_argument("--count", type=int, default=1, help="frames to publish (default 1; 0 = until interrupted)")
    p.add_argument("--rate", type=float, default=1.0, help="frames per second (default %(default)s)")
    a = p.parse_args(argv)
    if a.rate <= 0:
        p.error("--rate must be positive")
    name, _, _ = read_camera_json(a.camera_info)
    camera = a.camera or name or "camera0"
    frame = frame_from_files(a.depth, a.camera_info, a.color, camera=camera)
    with connect(a.connect, cell=a.cell) as client:
        bridge = SensorBridge(client, camera=camera)
        i = 0
        try:
            while a.count == 0 or i < a.count:
                i += 1
                frame.seq = i
                frame.stamp_ns = time.time_ns()
                n = bridge.publish(frame)
                print(f"published frame {i} ({n} bytes) on {bridge.key}", flush=True)
                if a.count == 0 or i < a.count:
                    time.sleep(1.0 / a.rate)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
