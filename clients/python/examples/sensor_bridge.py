#!/usr/bin/env python3
"""Publish RGB-D frames from image files to rummage's perception, in the native wire format.

    python3 sensor_bridge.py --connect tcp/127.0.0.1:7447 --cell cell0 \\
        --depth depth.png --color color.png --camera-info camera.json --count 0 --rate 2

depth.png: 16-bit greyscale PNG, depth along the optical axis in millimetres (0 = invalid).
color.png: optional colour PNG of the same size.
camera.json: {"camera": "camera0", "intrinsics": {width, height, fx, fy, cx, cy},
              "pose": {"position": [x, y, z], "orientation": [qx, qy, qz, qw]}}
             (optical frame in the world frame; a rummage scene file works too).

The same program is installed as `rummage-sensor-bridge`; the code is
`rummage_client.bridge` (SensorBridge, frame_from_files, encode_rgbd_frame).
"""

import sys

from rummage_client.bridge import main

if __name__ == "__main__":
    sys.exit(main())
