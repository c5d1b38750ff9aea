//! Probe: how much of the workspace the robot hides from candidate camera poses (run with --ignored).

use rummage_geom::Pose;
use rummage_msgs::sensor::{LABEL_ROBOT, LABEL_WORKSPACE};
use rummage_robot::RobotModel;
use rummage_robot_driver::SimBackend;
use rummage_sim::{generate, GenerateOptions, World};

#[test]
#[ignore]
fn probe_cameras() {
    let mut scene = generate(&GenerateOptions {
        objects: 6,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    scene.objects.truncate(0);
    scene.objects.clear();
    let s0 = scene.clone();
    for eye in [
        [0.33, -0.04, 1.25],
        rummage_sim::generate::CAMERA_EYE,
        [0.55, -0.45, 1.6],
        [0.65, -0.35, 1.75],
    ] {
        let mut s = s0.clone();
        s.objects = vec![];
        s.target = rummage_msgs::ObjectId(0);
        s.camera.pose = Pose::look_at_optical(eye, [0.87, 0.0, 0.9]);
        let b = SimBackend::new(
            {
                let mut t = scene.clone();
                t.camera = s.camera.clone();
                t
            },
            RobotModel::default_sda10f(),
        );
        let robot = b.robot_renderables();
        let w = World::new(b.world().scene().clone());
        let with = w.render(320, 320, &robot);
        let without = w.render(320, 320, &[]);
        let table = without.count_label(LABEL_WORKSPACE);
        let hidden = (0..with.labels.len())
            .filter(|&i| without.labels[i] == LABEL_WORKSPACE && with.labels[i] == LABEL_ROBOT)
            .count();
        println!("eye {eye:?}: table px {table}, hidden by robot {hidden}");
    }
}
