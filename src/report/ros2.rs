//! A run as ROS 2 messages (CDR under `ros2msg` schemas), into an MCAP file
//! or a rosbag2 folder ([`crate::ros2::bag`]): the topics the servo node
//! publishes and subscribes to, so a run and a cell's recording read alike.
//! Each message is stamped with the step's time t (header stamp = log time
//! = round(t * 1e9) ns).
//!
//! | topic | type | per step |
//! |---|---|---|
//! | `/camera/image_raw` | `sensor_msgs/msg/Image` (mono8: the frame the servo segmented, or one rendered at the step's pose) | 1 |
//! | `/camera/camera_info` | `sensor_msgs/msg/CameraInfo` | 1 |
//! | `/servo/image_annotated` | `sensor_msgs/msg/Image` (rgb8: the outline and centroids drawn) | 1 |
//! | `/joint_states` | `sensor_msgs/msg/JointState` | 1 (arm plants) |
//! | `/tf` | `tf2_msgs/msg/TFMessage`: world -> the URDF's links -> camera, world -> target, camera -> target_estimate | 1 |
//! | `/servo/joint_velocity` | `std_msgs/msg/Float64MultiArray`: qd, rad/s, in `/joint_states` order | 1 (arm plants) |
//! | `/servo/twist` | `geometry_msgs/msg/TwistStamped`: u = (v, w) in `camera` | 1 |
//! | `/servo/features` | `std_msgs/msg/Float64MultiArray`: 2 x 6, s then s* | 1 |
//! | `/servo/error` | `std_msgs/msg/Float64MultiArray`: e = s - s* | 1 |
//! | `/servo/estimate`, `/servo/truth` | `std_msgs/msg/Float64MultiArray`: beta, gamma (rad), Z (m), A, B, C | 1 each |
//!
//! The features and errors are in the loop's units (normalized image
//! coordinates, radians), as `log.csv` has them; each array's layout labels
//! its values.

use super::mcap::McapScene;
use crate::ros2::bag::{BagError, BagStats, BagWriter};
use crate::ros2::msg::{
    CameraInfo, Float64MultiArray, Header, Image, JointState, MultiArrayDimension, MultiArrayLayout, Time, TransformStamped, Twist,
    TwistStamped,
};
use crate::ros2::msg::{TfMessage, Transform};
use image::GrayImage;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::estimator::pose::{Tilt, view_pose};
use moment_servo_core::plane::Plane;
use moment_servo_core::servo::Step;
use moment_servo_core::source::SegmentedImage;
use nalgebra::Isometry3;

/// The topics, as the servo node's defaults name them.
pub mod topics {
    pub const IMAGE: &str = "/camera/image_raw";
    pub const CAMERA_INFO: &str = "/camera/camera_info";
    pub const ANNOTATED: &str = "/servo/image_annotated";
    pub const JOINT_STATES: &str = "/joint_states";
    pub const TF: &str = "/tf";
    pub const JOINT_VELOCITY: &str = "/servo/joint_velocity";
    pub const TWIST: &str = "/servo/twist";
    pub const FEATURES: &str = "/servo/features";
    pub const ERROR: &str = "/servo/error";
    pub const ESTIMATE: &str = "/servo/estimate";
    pub const TRUTH: &str = "/servo/truth";
}

/// The label of the estimate and truth arrays.
pub const ESTIMATE_LABEL: &str = "beta_rad gamma_rad depth_m plane_A plane_B plane_C";

/// round(t * 1e9) ns, clamped at 0.
pub fn nanos(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

/// The `CameraInfo` of pinhole intrinsics: K = [px 0 u0; 0 py v0; 0 0 1],
/// R = I, P = [K | 0], `plumb_bob` with d = (k1, k2, p1, p2, k3).
pub fn camera_info(header: Header, cam: &Intrinsics, d: [f64; 5]) -> CameraInfo {
    CameraInfo {
        header,
        height: cam.height,
        width: cam.width,
        distortion_model: "plumb_bob".into(),
        d: d.to_vec(),
        k: [cam.px, 0.0, cam.u0, 0.0, cam.py, cam.v0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [cam.px, 0.0, cam.u0, 0.0, 0.0, cam.py, cam.v0, 0.0, 0.0, 0.0, 1.0, 0.0],
        ..CameraInfo::default()
    }
}

/// A mono8 image message of an 8-bit image (step = width).
pub fn mono8(header: Header, img: &GrayImage) -> Image {
    Image {
        header,
        height: img.height(),
        width: img.width(),
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: img.width(),
        data: img.as_raw().clone(),
    }
}

/// An rgb8 image message (step = 3 width).
pub fn rgb8(header: Header, img: &image::RgbImage) -> Image {
    Image {
        header,
        height: img.height(),
        width: img.width(),
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 3 * img.width(),
        data: img.as_raw().clone(),
    }
}

/// The features array: 2 x 6, row 0 s and row 1 s* (dim 0 "s s_star",
/// size 2, stride 12; dim 1 the feature names, size 6, stride 6).
pub fn features(names: &[&str; 6], s: &[f64; 6], s_star: &[f64; 6]) -> Float64MultiArray {
    let dim = vec![
        MultiArrayDimension { label: "s s_star".into(), size: 2, stride: 12 },
        MultiArrayDimension { label: names.join(" "), size: 6, stride: 6 },
    ];
    Float64MultiArray { layout: MultiArrayLayout { dim, data_offset: 0 }, data: s.iter().chain(s_star).copied().collect() }
}

/// The estimate (or truth) array: (beta, gamma, Z, A, B, C), labelled [`ESTIMATE_LABEL`].
pub fn estimate(beta: f64, gamma: f64, z: f64, plane: &Plane) -> Float64MultiArray {
    Float64MultiArray::labelled(ESTIMATE_LABEL, vec![beta, gamma, z, plane.a, plane.b, plane.c])
}

/// The target's pose the features and estimates describe, in the camera
/// frame, for the paper's features (s_1, s_2 = x_g, y_g): its centre seen
/// at (x_g, y_g) at the estimated depth Z, tilted by the estimated (beta,
/// gamma): c_T_o = (cd_R_c^T, Z (x_g, y_g, 1)) with cd_R_c = Ry(gamma)
/// Rx(beta) ([`view_pose`]). The turn about the optical axis is not
/// estimated and is left 0.
pub fn target_estimate(x_g: f64, y_g: f64, z: f64, beta: f64, gamma: f64) -> Option<Isometry3<f64>> {
    (z.is_finite() && z > 0.0 && [x_g, y_g, beta, gamma].iter().all(|v| v.is_finite()))
        .then(|| view_pose(Tilt::new(beta, gamma), x_g, y_g, z))
}

fn stamped(header: &Header, parent: &str, child: &str, p: &Isometry3<f64>) -> TransformStamped {
    TransformStamped {
        header: Header { frame_id: parent.to_string(), ..header.clone() },
        child_frame_id: child.to_string(),
        transform: Transform::of(p),
    }
}

/// A run being written as ROS 2 messages.
pub struct Ros2Log<'a> {
    bag: BagWriter,
    scene: McapScene<'a>,
}

impl<'a> Ros2Log<'a> {
    pub fn new(bag: BagWriter, scene: McapScene<'a>) -> Self {
        Self { bag, scene }
    }

    /// Writes one step's messages (see the module's table); the image is
    /// the segmented frame where `segmented` is given, else `image`.
    pub fn step(&mut self, s: &Step, image: Option<&GrayImage>, segmented: Option<&SegmentedImage>) -> Result<(), BagError> {
        let ns = nanos(s.t_s);
        let header = Header::new(Time::from_nanos(ns), "camera");
        let cam = self.scene.cam;
        let c_t_o = s.b_t_c.inverse() * self.scene.w_t_o;
        if let Some(img) = segmented.map(|g| &g.image).or(image) {
            self.bag.write(topics::IMAGE, ns, &mono8(header.clone(), img))?;
            let centroid = segmented.and_then(|g| g.centroid_px).map(|[u, v]| (u, v));
            let annotated = super::plots::annotate(img, self.scene.target, &cam, &c_t_o, centroid);
            self.bag.write(topics::ANNOTATED, ns, &rgb8(header.clone(), &annotated))?;
        }
        self.bag.write(topics::CAMERA_INFO, ns, &camera_info(header.clone(), &cam, [0.0; 5]))?;

        let mut tf: Vec<TransformStamped> = self.scene.frame_tree(s).iter().map(|(p, c, x)| stamped(&header, p, c, x)).collect();
        if self.scene.feature_names[0] == "x_g"
            && let Some(p) = target_estimate(s.s[0], s.s[1], s.z_est, s.beta_est, s.gamma_est)
        {
            tf.push(stamped(&header, "camera", "target_estimate", &p));
        }
        self.bag.write(topics::TF, ns, &TfMessage { transforms: tf })?;

        if let (Some(robot), Some((q, qd))) = (self.scene.robot, &s.joints) {
            let js = JointState {
                header: Header::new(header.stamp, ""),
                name: robot.joint_names().iter().map(|n| n.to_string()).collect(),
                position: q.clone(),
                velocity: qd.clone(),
                effort: Vec::new(),
            };
            self.bag.write(topics::JOINT_STATES, ns, &js)?;
            self.bag.write(topics::JOINT_VELOCITY, ns, &Float64MultiArray { data: qd.clone(), ..Float64MultiArray::default() })?;
        }
        let u: [f64; 6] = s.u.into();
        self.bag.write(topics::TWIST, ns, &TwistStamped { header: header.clone(), twist: Twist::of(&u) })?;
        let names = &self.scene.feature_names;
        self.bag.write(topics::FEATURES, ns, &features(names, &s.s.into(), &s.s_star.into()))?;
        self.bag.write(topics::ERROR, ns, &Float64MultiArray::labelled(&names.join(" "), s.e.iter().copied().collect()))?;
        self.bag.write(topics::ESTIMATE, ns, &estimate(s.beta_est, s.gamma_est, s.z_est, &s.plane_est))?;
        self.bag.write(topics::TRUTH, ns, &estimate(s.beta_true, s.gamma_true, s.z_true, &s.plane_true))?;
        Ok(())
    }

    pub fn finish(self) -> Result<BagStats, BagError> {
        self.bag.finish()
    }
}
