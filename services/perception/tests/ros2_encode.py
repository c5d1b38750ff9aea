"""Independent CDR encoder for the ros2_cdr test: rosbags encodes a
sensor_msgs/Image (depth, with row padding) and a CameraInfo.

usage: ros2_encode.py RAW WIDTH HEIGHT ENCODING PAD FX FY CX CY SEC NSEC OUTDIR
RAW holds the unpadded little-endian depth rows; PAD bytes are appended to
each row; CX, CY are in the ROS convention (pixel centres at integers).
"""
import sys

import numpy as np
from rosbags.typesys import Stores, get_typestore


def main():
    raw_path, w, h, enc, pad, fx, fy, cx, cy, sec, nsec, out = sys.argv[1:]
    w, h, pad, sec, nsec = int(w), int(h), int(pad), int(sec), int(nsec)
    fx, fy, cx, cy = float(fx), float(fy), float(cx), float(cy)
    raw = open(raw_path, "rb").read()
    row = len(raw) // h
    padded = b"".join(raw[v * row:(v + 1) * row] + b"\0" * pad for v in range(h))
    ts = get_typestore(Stores.ROS2_HUMBLE)
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    Image = ts.types["sensor_msgs/msg/Image"]
    CameraInfo = ts.types["sensor_msgs/msg/CameraInfo"]
    Roi = ts.types["sensor_msgs/msg/RegionOfInterest"]
    header = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="camera_optical_frame")
    img = Image(
        header=header,
        height=h,
        width=w,
        encoding=enc,
        is_bigendian=0,
        step=row + pad,
        data=np.frombuffer(padded, dtype=np.uint8),
    )
    info = CameraInfo(
        header=header,
        height=h,
        width=w,
        distortion_model="plumb_bob",
        d=np.zeros(5, dtype=np.float64),
        k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=np.float64),
        r=np.array([1, 0, 0, 0, 1, 0, 0, 0, 1], dtype=np.float64),
        p=np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], dtype=np.float64),
        binning_x=0,
        binning_y=0,
        roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )
    open(out + "/image.cdr", "wb").write(bytes(ts.serialize_cdr(img, Image.__msgtype__)))
    open(out + "/info.cdr", "wb").write(bytes(ts.serialize_cdr(info, CameraInfo.__msgtype__)))


if __name__ == "__main__":
    main()
