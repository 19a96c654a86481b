//! The realistic camera and its pipeline against the exact projected
//! polygon, in clutter, and a servo run that loses its target.

use moment_servo_core::moments::CentralMoments;
use moment_servo_core::servo::log::{CsvLog, header};
use moment_servo_core::servo::{FreeCamera, Method, Plant, Servo, StopReason};
use moment_servo_core::source::{ExactCamera, MomentSource, SourceError};
use moment_servo_core::target::Target;
use moment_servo_sim::render::{RealisticCamera, StillFrames};
use moment_servo_vision::sensor::SensorModel;
use moment_servo_workbench::scene::Scene;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn central(src: &dyn MomentSource, t: &Target, p: &Isometry3<f64>) -> CentralMoments {
    CentralMoments::from_raw(&src.moments(t, p, 3).unwrap()).unwrap()
}

/// At the realistic defaults near the desired depth, over tilts and seeds:
/// area within 1e-3 relative, centroid within 0.05 px of the exact polygon's
/// (measured: 3e-4 and 0.03 px at most, `examples/camera_check.rs`).
#[test]
fn pipeline_moments_are_near_the_exact_ones_at_the_defaults() {
    let sc = Scene::shipped("task1").unwrap();
    let exact = ExactCamera { cam: sc.camera };
    for (k, tilt) in [0.0f64, 25.0, 40.0].into_iter().enumerate() {
        let model = SensorModel { seed: 7 + k as u64, ..SensorModel::default() };
        let cam = RealisticCamera::new(sc.camera, model, sc.period_s, &sc.target).unwrap();
        let p = Isometry3::from_parts(
            Translation3::new(0.004, -0.003, 0.1),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt.to_radians())
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
        );
        let (a, b) = (central(&exact, &sc.target, &p), central(&cam, &sc.target, &p));
        let da = (b.area() / a.area() - 1.0).abs();
        let dc = ((b.xg() - a.xg()) * sc.camera.px).hypot((b.yg() - a.yg()) * sc.camera.py);
        assert!(da < 1e-3, "tilt {tilt}: area off by {da:.2e}");
        assert!(dc < 0.05, "tilt {tilt}: centroid off by {dc:.3} px");
    }
}

/// The training grid's still frames: each view's moments depend on its pose
/// alone (the same in any call order, and unchanged by the camera tracking
/// another view), two views draw different noise, and the moments stay
/// near the exact polygon's (area within 1e-3, centroid within 0.05 px).
#[test]
fn still_frames_depend_on_the_pose_alone() {
    let sc = Scene::shipped("task1").unwrap();
    let stills = StillFrames(RealisticCamera::new(sc.camera, SensorModel::default(), sc.period_s, &sc.target).unwrap());
    let exact = ExactCamera { cam: sc.camera };
    let pose = |tilt_deg: f64| {
        Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt_deg.to_radians()))
    };
    let (p, q) = (pose(10.0), pose(-10.0));
    let a = stills.moments(&sc.target, &p, 3).unwrap();
    let _ = stills.moments(&sc.target, &q, 3).unwrap();
    stills.0.moments(&sc.target, &q, 3).unwrap();
    let b = stills.moments(&sc.target, &p, 3).unwrap();
    assert_eq!(a, b, "the same pose gives the same frame");
    assert_ne!(StillFrames::frame_of(&p), StillFrames::frame_of(&q));
    let (e, r) = (central(&exact, &sc.target, &p), CentralMoments::from_raw(&a).unwrap());
    assert!((r.area() / e.area() - 1.0).abs() < 1e-3);
    assert!(((r.xg() - e.xg()) * sc.camera.px).hypot((r.yg() - e.yg()) * sc.camera.py) < 0.05);
}

/// In a cluttered frame (distractors brighter and larger than the target
/// in view, table texture, shading) the target's region is the one found.
#[test]
fn cluttered_scene_region_is_the_target() {
    let sc = Scene::shipped("task1").unwrap();
    let cam = RealisticCamera::new(sc.camera, SensorModel::default(), sc.period_s, &sc.target).unwrap();
    // The initial view: far, tilted, distractors in the frame.
    let m = cam.moments(&sc.target, &sc.initial.c_t_o, 2).unwrap();
    let r = cam.last_region().unwrap();
    assert!(r.components > 1, "the frame has distractors: {} components", r.components);
    let a = ExactCamera { cam: sc.camera }.moments(&sc.target, &sc.initial.c_t_o, 2).unwrap();
    let (ga, gb) = (a.centroid().unwrap(), m.centroid().unwrap());
    let d = ((ga.x - gb.x) * sc.camera.px).hypot((ga.y - gb.y) * sc.camera.py);
    assert!(d < 1.0, "centroid {d:.2} px from the exact one");
}

/// A source whose target vanishes after some frames (an occlusion): the
/// realistic camera renders a target, then a different, far one.
struct Occluded<'a> {
    cam: &'a RealisticCamera,
    after: usize,
    calls: std::sync::atomic::AtomicUsize,
    other: Target,
}

impl MomentSource for Occluded<'_> {
    fn moments(&self, t: &Target, p: &Isometry3<f64>, order: usize) -> Result<moment_servo_core::moments::Moments, SourceError> {
        let k = self.calls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        if k > self.after { self.cam.moments(&self.other, p, order) } else { self.cam.moments(t, p, order) }
    }
    fn intrinsics(&self) -> &moment_servo_core::camera::Intrinsics {
        self.cam.intrinsics()
    }
    fn image_border_px(&self) -> Option<f64> {
        self.cam.image_border_px()
    }
}

/// The target is swapped for a much smaller one mid-run: the run ends with
/// `lost_target` and its log holds every step up to then.
#[test]
fn a_lost_target_ends_the_run_with_its_stop_and_an_intact_log() {
    let sc = Scene::shipped("task1").unwrap();
    let cam = RealisticCamera::new(sc.camera, SensorModel::default(), sc.period_s, &sc.target).unwrap();
    let small = Target::from_polygon(
        "speck",
        vec![nalgebra::Point2::new(-0.002, -0.002), nalgebra::Point2::new(0.002, -0.002), nalgebra::Point2::new(0.0, 0.002)],
    )
    .unwrap();
    let src = Occluded { cam: &cam, after: 6, calls: 0.into(), other: small };
    let servo = Servo::new(sc.servo_config(Method::TRUE_ANGLES), &sc.target, &src, None, &sc.desired.c_t_o).unwrap();
    let mut plant = FreeCamera { b_t_c: Isometry3::identity(), b_t_o: sc.initial.c_t_o };
    let dir = std::env::temp_dir().join(format!("lost_target_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("log.csv");
    let mut log = CsvLog::create(&path, 0).unwrap();
    let mut n = 0;
    let out = servo.run(&mut plant, |s| {
        log.write(s).unwrap();
        n += 1;
    });
    drop(log);
    assert_eq!(out.reason, StopReason::LostTarget, "{}", out.detail);
    assert_eq!(out.reason.name(), "lost_target");
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), n + 1, "a header and one row per step");
    assert_eq!(lines[0].split(',').count(), header(0).len());
    assert!(lines[1..].iter().all(|l| l.split(',').count() == header(0).len()));
    assert!(n >= 5, "{n} steps");
    let _ = plant.c_t_o();
    std::fs::remove_dir_all(&dir).ok();
}

/// The statistics of a view's moments over many seeds of the camera: the
/// area (m00), the centroid (x_g, y_g, pixels) and the normalized second
/// central moments mu_20 / a^2, mu_11 / a^2, mu_02 / a^2, each a mean and a
/// standard deviation.
fn seed_stats(view: usize, seeds: std::ops::Range<u64>) -> [[f64; 2]; 6] {
    let sc = Scene::shipped("task1").unwrap();
    let still = |t: f64, z: f64| {
        Isometry3::from_parts(
            Translation3::new(0.006, -0.004, z),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), t.to_radians()) * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
        )
    };
    let rows: Vec<[f64; 6]> = seeds
        .clone()
        .map(|seed| {
            let model = SensorModel { seed, ..SensorModel::default() };
            let cam = RealisticCamera::new(sc.camera, model, sc.period_s, &sc.target).unwrap();
            let m = match view {
                0 => cam.moments(&sc.target, &still(0.0, 0.1), 3).unwrap(),
                1 => cam.moments(&sc.target, &sc.initial.c_t_o, 3).unwrap(),
                _ => {
                    // A camera moving at 0.1 m/s across and 0.5 rad/s about its axis: motion blur.
                    let p0 = still(25.0, 0.2);
                    cam.moments(&sc.target, &p0, 3).unwrap();
                    let p1 = Isometry3::from_parts(
                        Translation3::new(0.011, -0.004, 0.2),
                        p0.rotation * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.025),
                    );
                    cam.moments(&sc.target, &p1, 3).unwrap()
                }
            };
            let c = CentralMoments::from_raw(&m).unwrap();
            let a2 = c.area() * c.area();
            [c.area(), c.xg() * sc.camera.px, c.yg() * sc.camera.py, c.mu(2, 0) / a2, c.mu(1, 1) / a2, c.mu(0, 2) / a2]
        })
        .collect();
    let n = rows.len() as f64;
    std::array::from_fn(|k| {
        let mean = rows.iter().map(|r| r[k]).sum::<f64>() / n;
        let sd = (rows.iter().map(|r| (r[k] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        [mean, sd]
    })
}

/// The statistics of [`seed_stats`] over seeds 1..=200 from the camera
/// model's first implementation (commit 603a3fb: f64 throughout, the table
/// texture hashed per pixel, Box-Muller normals, shot and read noise drawn
/// apart), per view: [mean, standard deviation] of a, x_g, y_g, mu_20 / a^2,
/// mu_11 / a^2, mu_02 / a^2.
const FIRST_MODEL: [[[f64; 2]; 6]; 3] = [
    [
        [0.008673124420417013, 1.2245508313566995e-6],
        [64.86570991944903, 0.004661644481926698],
        [-43.2427531719103, 0.0031670347249031484],
        [0.14328453464311852, 1.9656749103572778e-5],
        [0.03728693857051418, 1.546053832842076e-5],
        [0.07087019699710898, 1.110653503590686e-5],
    ],
    [
        [0.00042444943526696, 1.2589152782533743e-5],
        [-151.99542180701403, 0.029737309547162236],
        [216.99491414305484, 0.05011200751956465],
        [0.14480328646154791, 0.005494088604344971],
        [-0.10164710160948237, 0.0027599746102111517],
        [0.13515188524145055, 0.0010785816885338529],
    ],
    [
        [0.0020132072739395632, 7.278336249741269e-7],
        [57.27618607912262, 0.005918586008251047],
        [-21.47127092362421, 0.0038389393139355767],
        [0.13248251878762185, 5.792574076849223e-5],
        [0.037603655097462406, 4.864953277825609e-5],
        [0.0776059320049117, 2.9707474292700887e-5],
    ],
];

/// The camera's outputs are those of its first implementation in
/// distribution: over 200 seeds, at the desired view, Task 1's initial
/// (far, tilted, in clutter) and a moving camera (motion blur), each
/// statistic's mean within 4 standard errors of the first model's, and its
/// spread within a factor 1.35 of it (the sampling error of a standard
/// deviation over 200 draws is 5 %).
#[test]
fn the_outputs_match_the_first_model_in_distribution() {
    let names = ["a", "x_g", "y_g", "mu20/a^2", "mu11/a^2", "mu02/a^2"];
    let mut failures = Vec::new();
    for (view, old) in FIRST_MODEL.iter().enumerate() {
        let new = seed_stats(view, 1..201);
        for k in 0..6 {
            let ([m0, s0], [m1, s1]) = (old[k], new[k]);
            let se = ((s0 * s0 + s1 * s1) / 200.0).sqrt();
            let ratio = s1 / s0;
            if (m1 - m0).abs() > 4.0 * se || !(1.0 / 1.35..=1.35).contains(&ratio) {
                failures.push(format!("view {view} {}: mean {m1:.6e} vs {m0:.6e} (se {se:.2e}), sd ratio {ratio:.3}", names[k]));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
