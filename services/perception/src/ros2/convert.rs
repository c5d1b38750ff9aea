//! ROS 2 images + camera info → [`RgbdFrame`].
//!
//! Intrinsics come from `k` (`fx = k[0]`, `fy = k[4]`, `cx = k[2]`,
//! `cy = k[5]`). ROS puts pixel centres at integer coordinates, rummage at
//! `+0.5` (see [`rummage_geom::CameraIntrinsics`]), so the principal point
//! is shifted by half a pixel. The camera's pose is not in these messages
//! (it comes from tf in ROS); it is given by configuration.

use super::msgs::{CameraInfo, Image};
use super::Ros2Error;
use rummage_geom::{CameraIntrinsics, Pose};
use rummage_msgs::sensor::{Depth, RgbdFrame};
use serde::{Deserialize, Serialize};

/// Configuration of a ROS 2 camera bridge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2CameraConfig {
    /// Camera name for the frames; default `"camera"`.
    pub camera: String,
    /// Pose of the optical frame in the world (robot base) frame; default:
    /// the paper's camera, at (0.33, −0.04, 1.25) looking at (0.87, 0, 0.90).
    pub pose: Pose,
}

impl Default for Ros2CameraConfig {
    fn default() -> Self {
        Ros2CameraConfig {
            camera: "camera".into(),
            pose: Pose::look_at_optical([0.33, -0.04, 1.25], [0.87, 0.0, 0.90]),
        }
    }
}

/// Checks an image's layout and returns the bytes of each row's pixels.
fn rows<'a>(img: &'a Image, role: &'static str, bpp: u64) -> Result<Vec<&'a [u8]>, Ros2Error> {
    let layout = |reason| Ros2Error::Layout {
        role,
        width: img.width,
        height: img.height,
        step: img.step,
        len: img.data.len(),
        reason,
    };
    let row = img.width as u64 * bpp;
    if (img.step as u64) < row {
        return Err(layout("step is shorter than a row of pixels"));
    }
    if img.height == 0 || img.width == 0 {
        return Err(layout("empty image"));
    }
    let need = img.step as u64 * (img.height as u64 - 1) + row;
    if (img.data.len() as u64) < need {
        return Err(layout("data is shorter than step × height"));
    }
    Ok((0..img.height as usize)
        .map(|v| {
            let s = v * img.step as usize;
            &img.data[s..s + row as usize]
        })
        .collect())
}

/// Decodes a depth image (`16UC1`/`mono16` millimetres, 0 invalid; `32FC1`
/// metres, NaN invalid), honouring `step` and `is_bigendian`.
pub fn decode_depth(img: &Image) -> Result<Depth, Ros2Error> {
    let be = img.is_bigendian != 0;
    match img.encoding.as_str() {
        "16UC1" | "mono16" => {
            let rows = rows(img, "depth", 2)?;
            Ok(Depth::Millimetres(
                rows.iter()
                    .flat_map(|r| r.chunks_exact(2))
                    .map(|c| {
                        let b = [c[0], c[1]];
                        if be {
                            u16::from_be_bytes(b)
                        } else {
                            u16::from_le_bytes(b)
                        }
                    })
                    .collect(),
            ))
        }
        "32FC1" => {
            let rows = rows(img, "depth", 4)?;
            Ok(Depth::Metres(
                rows.iter()
                    .flat_map(|r| r.chunks_exact(4))
                    .map(|c| {
                        let b = [c[0], c[1], c[2], c[3]];
                        if be {
                            f32::from_be_bytes(b)
                        } else {
                            f32::from_le_bytes(b)
                        }
                    })
                    .collect(),
            ))
        }
        e => Err(Ros2Error::Encoding {
            role: "depth",
            encoding: e.into(),
        }),
    }
}

/// Decodes a colour image (`rgb8` or `bgr8`) into packed `rgb8`.
pub fn decode_colour(img: &Image) -> Result<Vec<u8>, Ros2Error> {
    let bgr = match img.encoding.as_str() {
        "rgb8" => false,
        "bgr8" => true,
        e => {
            return Err(Ros2Error::Encoding {
                role: "colour",
                encoding: e.into(),
            })
        }
    };
    let rows = rows(img, "colour", 3)?;
    Ok(rows
        .iter()
        .flat_map(|r| r.chunks_exact(3))
        .flat_map(|c| {
            if bgr {
                [c[2], c[1], c[0]]
            } else {
                [c[0], c[1], c[2]]
            }
        })
        .collect())
}

/// Intrinsics from a camera info (`k`, half-pixel shift of the principal point).
pub fn intrinsics(info: &CameraInfo) -> Result<CameraIntrinsics, Ros2Error> {
    let k = CameraIntrinsics {
        width: info.width,
        height: info.height,
        fx: info.k[0],
        fy: info.k[4],
        cx: info.k[2] + 0.5,
        cy: info.k[5] + 0.5,
    };
    if !k.is_valid() {
        return Err(Ros2Error::CameraInfo(format!("unusable intrinsics {k:?}")));
    }
    Ok(k)
}

/// Builds a frame from a depth image, an optional colour image (same size),
/// the camera info and the configured pose. `seq` numbers the frame.
pub fn to_rgbd_frame(
    depth: &Image,
    colour: Option<&Image>,
    info: &CameraInfo,
    cfg: &Ros2CameraConfig,
    seq: u64,
) -> Result<RgbdFrame, Ros2Error> {
    let k = intrinsics(info)?;
    if depth.width != info.width || depth.height != info.height {
        return Err(Ros2Error::CameraInfo(format!(
            "camera info is {}×{}, depth image {}×{}",
            info.width, info.height, depth.width, depth.height
        )));
    }
    let d = decode_depth(depth)?;
    let color = match colour {
        Some(c) => {
            if c.width != depth.width || c.height != depth.height {
                return Err(Ros2Error::CameraInfo(format!(
                    "colour image is {}×{}, depth image {}×{}",
                    c.width, c.height, depth.width, depth.height
                )));
            }
            Some(decode_colour(c)?)
        }
        None => None,
    };
    let st = depth.header.stamp;
    let stamp_ns = if st.sec < 0 {
        0
    } else {
        st.sec as u64 * 1_000_000_000 + st.nanosec as u64
    };
    Ok(RgbdFrame {
        camera: cfg.camera.clone(),
        seq,
        stamp_ns,
        intrinsics: k,
        camera_pose: cfg.pose,
        depth: d,
        color,
        segmentation: None,
    })
}

/// Encodes a frame's images and intrinsics as ROS 2 messages (depth in the
/// frame's own encoding; rows padded to `step = row + pad` bytes): the
/// inverse of [`to_rgbd_frame`], for tests and bridges.
pub fn from_rgbd_frame(
    frame: &RgbdFrame,
    pad: u32,
    big_endian: bool,
) -> (Image, Option<Image>, CameraInfo) {
    let k = frame.intrinsics;
    let header = super::msgs::Header {
        stamp: super::msgs::Time {
            sec: (frame.stamp_ns / 1_000_000_000) as i32,
            nanosec: (frame.stamp_ns % 1_000_000_000) as u32,
        },
        frame_id: format!("{}_optical_frame", frame.camera),
    };
    let (w, h) = (k.width as usize, k.height as usize);
    let (encoding, bpp) = match frame.depth {
        Depth::Millimetres(_) => ("16UC1", 2),
        Depth::Metres(_) => ("32FC1", 4),
    };
    let step = (w * bpp) as u32 + pad;
    let mut data = Vec::with_capacity(step as usize * h);
    for v in 0..h {
        for u in 0..w {
            let i = u + w * v;
            match &frame.depth {
                Depth::Millimetres(d) => data.extend_from_slice(&if big_endian {
                    d[i].to_be_bytes()
                } else {
                    d[i].to_le_bytes()
                }),
                Depth::Metres(d) => data.extend_from_slice(&if big_endian {
                    d[i].to_be_bytes()
                } else {
                    d[i].to_le_bytes()
                }),
            }
        }
        data.extend(std::iter::repeat_n(0u8, pad as usize));
    }
    let depth = Image {
        header: header.clone(),
        height: k.height,
        width: k.width,
        encoding: encoding.into(),
        is_bigendian: big_endian as u8,
        step,
        data,
    };
    let colour = frame.color.as_ref().map(|c| Image {
        header: header.clone(),
        height: k.height,
        width: k.width,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 3 * k.width,
        data: c.clone(),
    });
    let (cx, cy) = (k.cx - 0.5, k.cy - 0.5);
    let info = CameraInfo {
        header,
        height: k.height,
        width: k.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [k.fx, 0.0, cx, 0.0, k.fy, cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [k.fx, 0.0, cx, 0.0, 0.0, k.fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: Default::default(),
    };
    (depth, colour, info)
}
