//! One frame through the whole perception pipeline.

use crate::cloud::Cloud;
use crate::config::PerceptionConfig;
use crate::error::PerceptionError;
use crate::recognise::{recognise, Detection};
use crate::segment::{from_depth, from_mask, Segment, Segmentation};
use crate::tracker::Tracker;
use rummage_msgs::objects::{LabelledFrame, ModelLibrary, ObjectStatus, PerceivedObjects};
use rummage_msgs::sensor::{
    RgbdFrame, LABEL_NONE, LABEL_OBJECT_BASE, LABEL_ROBOT, LABEL_WORKSPACE,
};

/// What one frame produced.
#[derive(Clone, Debug)]
pub struct PerceptionOutput {
    /// The belief after the frame.
    pub objects: PerceivedObjects,
    /// The frame (colour and segmentation stripped) with perception's
    /// per-pixel labels, for mapping.
    pub labelled: LabelledFrame,
    /// This frame's detections (for diagnostics and benchmarks).
    pub detections: Vec<Detection>,
}

/// The perception pipeline with its belief.
#[derive(Clone, Debug)]
pub struct Perception {
    config: PerceptionConfig,
    library: ModelLibrary,
    tracker: Tracker,
}

impl Perception {
    /// A pipeline for the known model library.
    pub fn new(config: PerceptionConfig, library: ModelLibrary) -> Result<Self, PerceptionError> {
        for m in &library.models {
            m.shape.validate().map_err(|e| PerceptionError::Library {
                model: m.id.0,
                reason: e.to_string(),
            })?;
        }
        Ok(Perception {
            config,
            library,
            tracker: Tracker::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PerceptionConfig {
        &self.config
    }

    /// The tracker (current belief).
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The model library.
    pub fn library(&self) -> &ModelLibrary {
        &self.library
    }

    /// The robot let `object` go at `pose` (see [`Tracker::released`]);
    /// false for an object the belief does not know.
    pub fn released(&mut self, object: rummage_msgs::ObjectId, pose: rummage_geom::Pose) -> bool {
        self.tracker.released(object, pose)
    }

    /// Segments a validated frame: from its instance mask when it has one,
    /// else from depth alone.
    pub fn segment(
        &self,
        frame: &RgbdFrame,
        cloud: &Cloud,
        robot_mask: Option<&[bool]>,
    ) -> Segmentation {
        match &frame.segmentation {
            Some(labels) => from_mask(
                frame,
                cloud,
                labels,
                robot_mask,
                self.config.min_segment_pixels,
            ),
            None => from_depth(frame, cloud, robot_mask, &self.config),
        }
    }

    /// Merges segments recognised as the same model close together (one
    /// object split by an occluder in depth-only segmentation) and
    /// recognises again.
    fn merge_split(
        &self,
        frame: &RgbdFrame,
        segs: Vec<Segment>,
        dets: Vec<Detection>,
    ) -> Vec<Detection> {
        let n = segs.len();
        let mut group: Vec<usize> = (0..n).collect();
        let mut merged_any = false;
        for i in 0..n {
            for j in (i + 1)..n {
                let (a, b) = (&dets[i], &dets[j]);
                if a.model.is_none() || a.model != b.model || group[j] != j {
                    continue;
                }
                let r = a
                    .model
                    .and_then(|m| self.library.get(m))
                    .map(|m| m.shape.footprint_radius())
                    .unwrap_or(0.0);
                let d = (0..3)
                    .map(|k| (a.pose.position[k] - b.pose.position[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < 2.0 * r {
                    group[j] = group[i];
                    merged_any = true;
                }
            }
        }
        if !merged_any {
            return dets;
        }
        let mut out: Vec<Segment> = Vec::new();
        for i in 0..n {
            if group[i] != i {
                continue;
            }
            let mut s = segs[i].clone();
            for j in (i + 1)..n {
                if group[j] == i {
                    s.pixels.extend_from_slice(&segs[j].pixels);
                    s.points.extend_from_slice(&segs[j].points);
                }
            }
            out.push(s);
        }
        recognise(&out, &self.library, frame, &self.config)
    }

    /// Processes one frame. `robot_mask` (one flag per pixel, `true` = the
    /// robot) lets the caller filter the robot out of depth-only frames:
    /// the service shell computes it by rendering the robot model at the
    /// current joint state. Pixels labelled `LABEL_ROBOT` in an instance
    /// mask are always ignored.
    pub fn process(
        &mut self,
        frame: &RgbdFrame,
        robot_mask: Option<&[bool]>,
    ) -> Result<PerceptionOutput, PerceptionError> {
        self.process_holding(frame, robot_mask, None)
    }

    /// [`Perception::process`] while the robot reports holding an object:
    /// `held` is the object and the tool position (world) at the frame's
    /// joint state; the pixels within the object's reach of the tool are
    /// masked like the robot ([`crate::held`]).
    pub fn process_holding(
        &mut self,
        frame: &RgbdFrame,
        robot_mask: Option<&[bool]>,
        held: Option<(rummage_msgs::ObjectId, [f64; 3])>,
    ) -> Result<PerceptionOutput, PerceptionError> {
        frame.validate()?;
        let n = frame.intrinsics.pixel_count();
        if let Some(m) = robot_mask {
            if m.len() != n {
                return Err(PerceptionError::RobotMask {
                    got: m.len(),
                    expected: n,
                });
            }
        }
        let cloud = Cloud::new(frame);
        let with_held: Option<Vec<bool>> = held.map(|(object, tool)| {
            let near = crate::held::near_tool_mask(&cloud, tool, self.held_reach(object));
            match robot_mask {
                Some(m) => m.iter().zip(near).map(|(&a, b)| a || b).collect(),
                None => near,
            }
        });
        let robot_mask = with_held.as_deref().or(robot_mask);
        let seg = self.segment(frame, &cloud, robot_mask);
        let dets = recognise(&seg.segments, &self.library, frame, &self.config);
        let dets = self.merge_split(frame, seg.segments, dets);
        let (objects, ids) = self
            .tracker
            .update(&dets, frame, &self.library, &self.config);
        let mut labels: Vec<u32> = (0..n)
            .map(|i| {
                if cloud.points[i].is_none() {
                    LABEL_NONE
                } else if seg.workspace[i] {
                    LABEL_WORKSPACE
                } else {
                    LABEL_NONE
                }
            })
            .collect();
        for (d, id) in dets.iter().zip(&ids) {
            for &p in &d.pixels {
                labels[p] = LABEL_OBJECT_BASE + id.0;
            }
        }
        let robot = |i: usize| {
            robot_mask.is_some_and(|m| m[i])
                || frame
                    .segmentation
                    .as_ref()
                    .is_some_and(|s| s[i] == LABEL_ROBOT)
        };
        for (i, l) in labels.iter_mut().enumerate() {
            if robot(i) {
                *l = LABEL_ROBOT;
            }
        }
        let mut stripped = frame.clone();
        stripped.color = None;
        stripped.segmentation = None;
        let _ = ObjectStatus::Recognised;
        Ok(PerceptionOutput {
            labelled: LabelledFrame {
                frame: stripped,
                labels,
                objects: objects.clone(),
            },
            objects,
            detections: dets,
        })
    }
}
