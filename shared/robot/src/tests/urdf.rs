use super::temp_dir;
use crate::{load_urdf_file, load_urdf_str, LinkShape, LoadOptions, RobotError};
use std::fmt::Write as _;

/// An ASCII STL of an axis-aligned cube of side `s` centred at `c`.
fn ascii_cube(s: f64, c: [f64; 3]) -> String {
    let h = s / 2.0;
    let v = |i: usize| {
        [
            c[0] + if i & 1 == 0 { -h } else { h },
            c[1] + if i & 2 == 0 { -h } else { h },
            c[2] + if i & 4 == 0 { -h } else { h },
        ]
    };
    // Two triangles per face, as vertex-index quads.
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let mut out = String::from("solid cube\n");
    for q in quads {
        for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            out.push_str("  facet normal 0 0 0\n    outer loop\n");
            for i in tri {
                let p = v(i);
                writeln!(out, "      vertex {} {} {}", p[0], p[1], p[2]).unwrap();
            }
            out.push_str("    endloop\n  endfacet\n");
        }
    }
    out.push_str("endsolid cube\n");
    out
}

/// A binary STL of the same cube.
fn binary_cube(s: f64) -> Vec<u8> {
    let text = ascii_cube(s, [0.0; 3]);
    let verts: Vec<[f32; 3]> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("vertex "))
        .map(|l| {
            let v: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&((verts.len() / 3) as u32).to_le_bytes());
    for tri in verts.chunks(3) {
        b.extend_from_slice(&[0u8; 12]);
        for v in tri {
            for x in v {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

fn mesh_urdf(collision_file: &str, scale: &str) -> String {
    format!(
        r#"<robot name="m">
  <link name="base"/>
  <link name="body">
    <visual><geometry><mesh filename="package://not_installed/visual.dae"/></geometry></visual>
    <collision><origin xyz="0 0 0.5"/><geometry><mesh filename="{collision_file}" scale="{scale}"/></geometry></collision>
  </link>
  <joint name="j" type="revolute">
    <parent link="base"/><child link="body"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/>
  </joint>
</robot>"#
    )
}

fn hull_extent(tree: &crate::RobotTree) -> ([f64; 3], [f64; 3], usize) {
    let g = &tree.links[tree.link_index("body").unwrap()].collisions[0];
    let LinkShape::Convex { hull } = &g.shape else {
        panic!("expected a hull, got {}", g.shape.kind())
    };
    let a = hull.local_aabb();
    (
        [a.mins.x, a.mins.y, a.mins.z],
        [a.maxs.x, a.maxs.y, a.maxs.z],
        hull.points().len(),
    )
}

fn near(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
}

#[test]
fn stl_meshes_via_package_relative_and_ros_package_path() {
    let dir = temp_dir("stl");
    let pkg = dir.join("my_robot_description");
    std::fs::create_dir_all(pkg.join("meshes")).unwrap();
    std::fs::write(pkg.join("meshes/cube.stl"), ascii_cube(0.1, [0.0; 3])).unwrap();
    std::fs::write(pkg.join("meshes/cube_bin.stl"), binary_cube(0.2)).unwrap();

    // package:// through an explicit package path, with a scale.
    let opts = LoadOptions::default()
        .with_package_arg(&format!("my_robot_description={}", pkg.display()))
        .unwrap();
    let tree = load_urdf_str(
        &mesh_urdf("package://my_robot_description/meshes/cube.stl", "1 2 1"),
        &opts,
    )
    .unwrap();
    let (lo, hi, n) = hull_extent(&tree);
    assert_eq!(n, 8, "a cube's hull has 8 vertices");
    assert!(
        near(lo, [-0.05, -0.1, -0.05]) && near(hi, [0.05, 0.1, 0.05]),
        "{lo:?} {hi:?}"
    );

    // A relative path, resolved against the URDF file's directory.
    let urdf_path = pkg.join("robot.urdf");
    std::fs::write(&urdf_path, mesh_urdf("meshes/cube_bin.stl", "1 1 1")).unwrap();
    let tree = load_urdf_file(&urdf_path, &LoadOptions::default()).unwrap();
    let (lo, hi, _) = hull_extent(&tree);
    assert!(near(lo, [-0.1; 3]) && near(hi, [0.1; 3]), "{lo:?} {hi:?}");
    // The hull is placed at its collision origin (z = 0.5).
    assert!((tree.links[1].collisions[0].origin.translation.z - 0.5).abs() < 1e-12);

    // ROS_PACKAGE_PATH (only this test touches the variable).
    std::env::set_var(
        "ROS_PACKAGE_PATH",
        format!("/nonexistent:{}", dir.display()),
    );
    let tree = load_urdf_str(
        &mesh_urdf("package://my_robot_description/meshes/cube.stl", "1 1 1"),
        &LoadOptions::default(),
    );
    std::env::remove_var("ROS_PACKAGE_PATH");
    let (lo, _, _) = hull_extent(&tree.unwrap());
    assert!(near(lo, [-0.05; 3]));

    // Unknown package and unreadable file are typed errors naming the link.
    let e = load_urdf_str(
        &mesh_urdf("package://nope/cube.stl", "1 1 1"),
        &LoadOptions {
            use_ros_package_path: false,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, RobotError::UnknownPackage { link, package, .. } if link == "body" && package == "nope"),
        "{e}"
    );
    let e = load_urdf_str(
        &mesh_urdf("package://my_robot_description/meshes/missing.stl", "1 1 1"),
        &opts,
    )
    .unwrap_err();
    match &e {
        RobotError::Mesh { link, resolved, .. } => {
            assert_eq!(link, "body");
            assert_eq!(resolved, &pkg.join("meshes/missing.stl"));
        }
        other => panic!("unexpected {other}"),
    }
    assert!(e.to_string().contains("missing.stl"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn two_links(joint: &str) -> String {
    format!(r#"<robot name="t"><link name="a"/><link name="b"/>{joint}</robot>"#)
}

#[test]
fn broken_urdfs_give_typed_errors() {
    let o = LoadOptions {
        use_ros_package_path: false,
        ..Default::default()
    };
    let rev = |lower: &str, upper: &str, parent: &str| {
        format!(
            r#"<joint name="j" type="revolute"><parent link="{parent}"/><child link="b"/><axis xyz="0 0 1"/><limit lower="{lower}" upper="{upper}" velocity="1" effort="1"/></joint>"#
        )
    };
    let e = load_urdf_str(&two_links(&rev("-1", "1", "ghost")), &o).unwrap_err();
    assert_eq!(
        e,
        RobotError::UnknownLink {
            joint: "j".into(),
            role: "parent",
            link: "ghost".into()
        }
    );
    let e = load_urdf_str(&two_links(&rev("1", "-1", "a")), &o).unwrap_err();
    assert!(
        matches!(&e, RobotError::BadLimits { joint, .. } if joint == "j"),
        "{e}"
    );
    assert!(e.to_string().contains("lower 1 > upper -1"), "{e}");

    // A cycle with no root.
    let cyc = r#"<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
                 <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>"#;
    assert_eq!(
        load_urdf_str(&two_links(cyc), &o).unwrap_err(),
        RobotError::NoRootLink
    );
    // A cycle below a root.
    let cyc2 = r#"<robot name="t"><link name="r"/><link name="a"/><link name="b"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
    assert!(
        matches!(load_urdf_str(cyc2, &o).unwrap_err(), RobotError::Cycle { link } if link == "a")
    );
    // A link with two parents.
    let two = r#"<robot name="t"><link name="r"/><link name="a"/><link name="b"/>
        <joint name="ra" type="fixed"><parent link="r"/><child link="a"/></joint>
        <joint name="rb" type="fixed"><parent link="r"/><child link="b"/></joint>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#;
    assert!(
        matches!(load_urdf_str(two, &o).unwrap_err(), RobotError::MultipleParents { link, .. } if link == "b")
    );
    // Two disconnected links.
    assert!(matches!(
        load_urdf_str(&two_links(""), &o).unwrap_err(),
        RobotError::MultipleRoots { .. }
    ));
    // Mimic of a missing joint.
    let mimic = r#"<joint name="j" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
        <limit lower="0" upper="1" velocity="1" effort="1"/><mimic joint="leader"/></joint>"#;
    assert!(
        matches!(load_urdf_str(&two_links(mimic), &o).unwrap_err(), RobotError::BadMimic { joint, leader, .. } if joint == "j" && leader == "leader")
    );
    // Zero axis.
    let axis = r#"<joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint>"#;
    assert!(matches!(
        load_urdf_str(&two_links(axis), &o).unwrap_err(),
        RobotError::BadAxis { .. }
    ));
    // Bad geometry and unsupported joint types.
    let geo = r#"<robot name="t"><link name="a"><collision><geometry><sphere radius="-1"/></geometry></collision></link></robot>"#;
    assert!(
        matches!(load_urdf_str(geo, &o).unwrap_err(), RobotError::BadGeometry { link, .. } if link == "a")
    );
    let fl = r#"<joint name="f" type="floating"><parent link="a"/><child link="b"/></joint>"#;
    assert!(
        matches!(load_urdf_str(&two_links(fl), &o).unwrap_err(), RobotError::UnsupportedJointType { joint, .. } if joint == "f")
    );
    // Not XML at all.
    assert!(matches!(
        load_urdf_str("<robot", &o).unwrap_err(),
        RobotError::Parse(_)
    ));
    // Duplicate link.
    let dup = r#"<robot name="t"><link name="a"/><link name="a"/></robot>"#;
    assert!(
        matches!(load_urdf_str(dup, &o).unwrap_err(), RobotError::DuplicateLink { link } if link == "a")
    );
}

#[test]
fn capsules_and_continuous_joints_load() {
    let o = LoadOptions::default();
    let x = r#"<robot name="t">
      <link name="a"><collision><origin xyz="0 0 0.2" rpy="0 0 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry></collision>
        <collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision></link>
      <link name="b"/>
      <joint name="c" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 2"/></joint></robot>"#;
    let t = load_urdf_str(x, &o).unwrap();
    assert_eq!(t.links[0].collisions.len(), 2);
    assert!(
        matches!(t.links[0].collisions[0].shape, LinkShape::Capsule { radius, half_length } if radius == 0.05 && half_length == 0.15)
    );
    let c = &t.joints[0];
    assert!(c.lower.is_infinite() && c.upper.is_infinite());
    assert!((c.axis.into_inner() - nalgebra::Vector3::z()).norm() < 1e-12);
}
