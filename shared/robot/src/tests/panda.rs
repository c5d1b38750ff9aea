use super::panda_path;
use crate::inspect::{inspect_file, InspectReport};
use crate::{load_urdf_file, JointKind, LoadOptions, ModelSpec, RobotModel};
use nalgebra::Vector3;
use std::f64::consts::FRAC_PI_2;

fn panda() -> Option<RobotModel> {
    let tree = load_urdf_file(panda_path()?, &LoadOptions::default()).unwrap();
    Some(RobotModel::new(tree, &ModelSpec::new("panda_link0", "panda_link8")).unwrap())
}

fn close(a: Vector3<f64>, b: [f64; 3]) -> bool {
    (a - Vector3::from(b)).norm() < 1e-9
}

#[test]
fn panda_loads_with_primitives_and_ignores_missing_visual_meshes() {
    let Some(path) = panda_path() else { return };
    let text = std::fs::read_to_string(&path).unwrap();
    let tree = load_urdf_file(&path, &LoadOptions::default()).unwrap();
    assert_eq!(tree.links[tree.root].name, "panda_link0");
    assert_eq!(tree.collision_count(), text.matches("<collision>").count());
    assert!(tree.collision_count() > 30);
    let j = &tree.joints[tree.joint_index("panda_joint4").unwrap()];
    assert_eq!(j.kind, JointKind::Revolute);
    assert_eq!((j.lower, j.upper, j.velocity), (-3.0718, -0.0698, 2.175));
    let f2 = &tree.joints[tree.joint_index("panda_finger_joint2").unwrap()];
    assert_eq!(f2.kind, JointKind::Prismatic);
    assert_eq!(f2.mimic.as_ref().unwrap().joint, "panda_finger_joint1");
}

#[test]
fn panda_forward_kinematics_matches_hand_computation() {
    let Some(m) = panda() else { return };
    assert_eq!(m.dof(), 7);
    // Zero configuration, following the joint origins (all rotations are
    // ±90° about x):
    //   link1 = (0, 0, 0.333); link2: same point, frame Rx(−90°);
    //   joint3 offset (0, −0.316, 0) in Rx(−90°): y ↦ −z, so +0.316 z → (0, 0, 0.649);
    //   link3 frame Rx(−90°)Rx(90°) = I; joint4 offset (0.0825, 0, 0) → (0.0825, 0, 0.649);
    //   link4 frame Rx(90°): joint5 offset (−0.0825, 0.384, 0), y ↦ z → (0, 0, 1.033);
    //   link5 frame I, link6 frame Rx(90°); joint7 offset (0.088, 0, 0) → (0.088, 0, 1.033);
    //   link7 frame Rx(180°): z ↦ −z; joint8 offset (0, 0, 0.107) → (0.088, 0, 0.926).
    let z = m.link_poses(&[0.0; 7]);
    let l8 = m.link_index("panda_link8").unwrap();
    assert!(
        close(z[l8].translation.vector, [0.088, 0.0, 0.926]),
        "{:?}",
        z[l8].translation
    );
    assert!(close(
        z[m.link_index("panda_link5").unwrap()].translation.vector,
        [0.0, 0.0, 1.033]
    ));
    assert!((z[l8].rotation * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
    assert!(close(
        m.tool_pose(&[0.0; 7]).translation.vector,
        [0.088, 0.0, 0.926]
    ));

    // Joint 1 at +90° turns everything about z: x ↦ y.
    let q = [FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(close(
        m.tool_pose(&q).translation.vector,
        [0.0, 0.088, 0.926]
    ));

    // Joint 4 at −90°: link4 frame R4 = Rx(90°)Rz(−90°) maps x ↦ −z, y ↦ x.
    //   link5 = (0.0825, 0, 0.649) + R4(−0.0825, 0.384, 0) = (0.4665, 0, 0.7315);
    //   link6 frame = R4; joint7 offset (0.088, 0, 0) ↦ (0, 0, −0.088) → (0.4665, 0, 0.6435);
    //   link7 frame R4·Rx(90°) maps z ↦ R4(−y) = −x; link8 = (0.4665 − 0.107, 0, 0.6435).
    let q = [0.0, 0.0, 0.0, -FRAC_PI_2, 0.0, 0.0, 0.0];
    let p = m.link_poses(&q);
    assert!(close(
        p[m.link_index("panda_link5").unwrap()].translation.vector,
        [0.4665, 0.0, 0.7315]
    ));
    assert!(
        close(p[l8].translation.vector, [0.3595, 0.0, 0.6435]),
        "{:?}",
        p[l8].translation
    );
}

#[test]
fn panda_mimic_finger_follows_its_leader() {
    let Some(path) = panda_path() else { return };
    let tree = load_urdf_file(&path, &LoadOptions::default()).unwrap();
    let mut spec = ModelSpec::new("panda_link0", "panda_link8");
    spec.fixed_positions = vec![("panda_finger_joint1".into(), 0.03)];
    let m = RobotModel::new(tree.clone(), &spec).unwrap();
    let p = m.link_poses(&[0.0; 7]);
    let hand = p[m.link_index("panda_hand").unwrap()];
    let l = hand.inverse() * p[m.link_index("panda_leftfinger").unwrap()];
    let r = hand.inverse() * p[m.link_index("panda_rightfinger").unwrap()];
    assert!(close(l.translation.vector, [0.0, 0.03, 0.0584]));
    assert!(close(r.translation.vector, [0.0, -0.03, 0.0584]));
    // A chain through the finger makes it active; the mimic follows q.
    let m = RobotModel::new(tree, &ModelSpec::new("panda_hand", "panda_leftfinger")).unwrap();
    assert_eq!(m.active_joint_names(), vec!["panda_finger_joint1"]);
    let p = m.link_poses(&[0.02]);
    let hand = p[m.link_index("panda_hand").unwrap()];
    let r = hand.inverse() * p[m.link_index("panda_rightfinger").unwrap()];
    assert!(close(r.translation.vector, [0.0, -0.02, 0.0584]));
    // Out-of-range fixed values are clamped into the limits.
    assert_eq!(
        m.joint_positions(&[0.02])[m.tree().joint_index("panda_finger_joint2").unwrap()],
        0.02
    );
}

#[test]
fn panda_inspect_report() {
    let Some(path) = panda_path() else { return };
    let r: InspectReport = inspect_file(&path, &LoadOptions::default(), None).unwrap();
    assert_eq!(r.chain.base, "panda_link0");
    assert_eq!(r.chain.tip, "panda_hand_tcp");
    assert_eq!(r.chain.active_joints.len(), 7);
    assert_eq!(r.link_count, 13);
    let f2 = r
        .joints
        .iter()
        .find(|j| j.name == "panda_finger_joint2")
        .unwrap();
    assert_eq!(f2.kind, "prismatic");
    assert_eq!(f2.mimic.as_ref().unwrap().joint, "panda_finger_joint1");
    // Tool = panda_hand_tcp: link8 (0.088, 0, 0.926), hand z = −world z, tcp 0.1034 below.
    let t = r.tool_pose_at_zero.position;
    assert!(
        (t[0] - 0.088).abs() < 1e-9 && t[1].abs() < 1e-9 && (t[2] - 0.8226).abs() < 1e-9,
        "{t:?}"
    );
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["joints"][0]["type"], "revolute");
    assert!(json["joints"]
        .as_array()
        .unwrap()
        .iter()
        .any(|j| j["type"] == "fixed" && j["lower"].is_null()));
    let text = r.to_string();
    assert!(
        text.contains("panda_joint1") && text.contains("mimics panda_finger_joint1"),
        "{text}"
    );
}
