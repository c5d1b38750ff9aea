//! Unit tests of the collision model's private checks.

use super::*;
#[test]
fn fixed_links_clear_answers_as_testing_every_sphere() {
    use crate::environment::{EnvObject, WorkspaceBox};
    use crate::rng::SplitMix64;
    use nalgebra::UnitQuaternion;
    use rummage_geom::{GridSpec, Shape};
    let cm = CollisionModel::new(RobotModel::default_sda10f(), CollisionConfig::default());
    let mut poses = vec![Isometry3::identity(); cm.model.link_count()];
    cm.poses_into(cm.model.home(), 0.0, &mut poses);
    // Obstacles scattered around the pedestal and the torso.
    let (lo, hi) = cm.fixed.iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(mut lo, mut hi), &l| {
            for s in cm.spheres.link_spheres(l) {
                let c = poses[l] * s.center;
                for a in 0..3 {
                    lo[a] = lo[a].min(c[a] - 0.3);
                    hi[a] = hi[a].max(c[a] + 0.3);
                }
            }
            (lo, hi)
        },
    );
    let mut rng = SplitMix64::new(41);
    let at = |rng: &mut SplitMix64| {
        Point3::new(
            rng.uniform(lo[0], hi[0]),
            rng.uniform(lo[1], hi[1]),
            rng.uniform(lo[2], hi[2]),
        )
    };
    let (mut clear, mut met) = (0, 0);
    for k in 0..400 {
        let mut env = Environment::new();
        match k % 3 {
            0 => {
                let c = at(&mut rng);
                let mut b = WorkspaceBox::aabb(
                    [c.x - 0.05, c.y - 0.05, c.z - 0.05],
                    [c.x + 0.05, c.y + 0.05, c.z + 0.05],
                );
                b.pose.rotation =
                    UnitQuaternion::from_euler_angles(0.3, rng.uniform(-1.0, 1.0), 0.7);
                env.boxes.push(b);
            }
            1 => {
                let c = at(&mut rng);
                env.objects.push(EnvObject {
                    id: 3,
                    shape: Shape::Box {
                        size: [0.04, 0.06, 0.08],
                    },
                    pose: Isometry3::translation(c.x, c.y, c.z),
                });
            }
            _ => {
                let c = at(&mut rng);
                let grid = GridSpec::covering(
                    [c.x - 0.1, c.y - 0.1, c.z - 0.1],
                    [c.x + 0.1, c.y + 0.1, c.z + 0.1],
                    0.01,
                )
                .unwrap();
                let blocked = (0..grid.len()).map(|_| rng.next_f64() < 0.01).collect();
                env.set_voxels(grid, blocked);
            }
        }
        let opts = CheckOptions::default();
        let prep = cm.prepare(&env, &opts);
        let every = cm
            .fixed
            .iter()
            .all(|&l| cm.link_spheres_clear(&env, &prep, &opts, &poses, l));
        assert_eq!(
            cm.fixed_links_clear(&env, &prep, &opts, &poses),
            every,
            "case {k}"
        );
        if every {
            clear += 1;
        } else {
            met += 1;
        }
    }
    assert!(clear > 50 && met > 50, "{clear} clear, {met} met");
}

#[test]
fn a_report_keeps_each_contact_once_in_the_order_found() {
    let mut rep = CollisionReport::default();
    let mut expected = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    let mut x = 12345u64;
    for _ in 0..20_000 {
        // Many repeats among voxels, objects, boxes and links.
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let v = (x >> 33) as u32;
        let body = if v % 7 == 0 {
            Body::Held(v % 3)
        } else {
            Body::Link((v % 5) as usize)
        };
        let obstacle = match v % 4 {
            0 => Obstacle::Voxel([v % 9, (v / 9) % 9, (v / 81) % 5]),
            1 => Obstacle::Object(v % 11),
            2 => Obstacle::WorkspaceBox((v % 3) as usize),
            _ => Obstacle::Link((v % 13) as usize),
        };
        let c = Contact { body, obstacle };
        let key = format!("{c:?}");
        if seen.insert(key) {
            expected.push(c);
        }
        rep.push(c);
    }
    assert!(expected.len() > 500);
    assert_eq!(rep.contacts, expected);
    rep.clear();
    assert!(rep.is_free());
    rep.push(expected[0]);
    assert_eq!(rep.contacts, vec![expected[0]]);
}

#[test]
fn placed_spheres_are_the_source_in_order_on_the_stack_or_spilled() {
    for n in [0usize, 1, 31, 32, 33, 70] {
        let source = (0..n).map(|i| (Point3::new(i as f64, 0.0, 0.0), i as f64 * 0.5));
        let mut placed = PlacedSpheres::new(source.clone());
        let expected: Vec<_> = source.collect();
        assert_eq!(placed.get(), &expected[..], "{n} spheres");
        // A second use gives the same spheres without drawing again.
        assert_eq!(placed.get(), &expected[..], "{n} spheres, again");
    }
}
