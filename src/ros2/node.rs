//! The servo node's ends on ROS 2: the camera (an image topic) as the
//! loop's [`Camera`], the arm (`/joint_states` in, the command out) as the
//! loop's [`Arm`], and the servo's outputs as a [`StepSink`]. The loop, the
//! segmentation ([`moment_servo_arm::frame_source::FrameSource`]) and the
//! IK within the robot model's limits
//! ([`moment_servo_arm::arm_plant::ArmPlant`]) are those of every hardware
//! cell.
//!
//! **Safety.** The command is zero velocity unless a command is valid now:
//! each command is valid for the time [`ArmPlant`](moment_servo_arm::arm_plant::ArmPlant)
//! gives it (2 to 4 periods), and a watchdog thread publishes zero once it
//! has expired, since a `forward_command_controller` keeps the last command
//! forever. An image stream or `/joint_states` silent for longer than its
//! timeout is an error of the camera or the arm, which stops the loop, and
//! the loop's stop publishes zero; so do a lost target, a stop request
//! (Ctrl-C) and every error. Nothing moves before the first frame has been
//! segmented (the loop reads a frame before its first command).

use super::dds;
use super::msg::{Float64MultiArray, Header, Image, JointState, TfMessage, Time, Transform, TransformStamped, Twist, TwistStamped};
use crate::report::StepSink;
use crate::report::ros2 as run_msgs;
use image::GrayImage;
use moment_servo_arm::{Arm, ArmError, ArmState, Camera, CameraError, Frame};
use moment_servo_core::robot::Robot;
use moment_servo_core::servo::Step;
use moment_servo_core::source::SegmentedImage;
use moment_servo_core::target::Target;
use nalgebra::DVector;
use ros2_client::dds::{Publisher, Subscription};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the loops that wait on a topic look at it.
pub const POLL: Duration = Duration::from_micros(500);

/// What the node counts, shared by its parts.
#[derive(Debug, Default)]
pub struct Counters {
    pub frames_received: AtomicU64,
    pub joint_states_received: AtomicU64,
    /// Commands published by the loop (each step's).
    pub commands_sent: AtomicU64,
    /// Zero commands published (stops, the watchdog).
    pub zeros_sent: AtomicU64,
}

/// How the command leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandKind {
    /// `std_msgs/Float64MultiArray`: joint velocities, rad/s, in the robot
    /// model's joint order (a velocity `forward_command_controller`'s `joints`).
    JointVelocity,
    /// `geometry_msgs/TwistStamped`: the camera's twist in the camera frame,
    /// c_J(q) qd (MoveIt Servo).
    Twist,
}

/// The command's publisher, its zero and the validity the watchdog keeps.
pub struct CommandOut {
    kind: CommandKind,
    joints: Option<Publisher<Float64MultiArray>>,
    twist: Option<Publisher<TwistStamped>>,
    dof: usize,
    camera_frame: String,
    /// Until when the last command is valid; `None`: zero is out.
    valid_until: Mutex<Option<Instant>>,
    counters: Arc<Counters>,
    start: Instant,
}

impl CommandOut {
    pub fn new(
        kind: CommandKind,
        joints: Option<Publisher<Float64MultiArray>>,
        twist: Option<Publisher<TwistStamped>>,
        dof: usize,
        camera_frame: &str,
        counters: Arc<Counters>,
    ) -> Self {
        Self { kind, joints, twist, dof, camera_frame: camera_frame.into(), valid_until: Mutex::new(None), counters, start: Instant::now() }
    }

    fn stamp(&self) -> Time {
        Time::from_nanos(u64::try_from(self.start.elapsed().as_nanos()).unwrap_or(u64::MAX))
    }

    /// Publishes joint velocities `qd` (or, for [`CommandKind::Twist`], the
    /// twist `u`), valid for `validity`.
    fn send(&self, qd: &[f64], u: &[f64; 6], validity: Duration) -> Result<(), String> {
        let mut v = self.valid_until.lock().map_err(|_| "the command lock is poisoned".to_string())?;
        self.publish(qd, u)?;
        *v = Some(Instant::now() + validity);
        self.counters.commands_sent.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn publish(&self, qd: &[f64], u: &[f64; 6]) -> Result<(), String> {
        match self.kind {
            CommandKind::JointVelocity => match &self.joints {
                Some(p) => p.publish(Float64MultiArray { data: qd.to_vec(), ..Float64MultiArray::default() }).map_err(|e| format!("{e:?}")),
                None => Err("no joint velocity publisher".into()),
            },
            CommandKind::Twist => match &self.twist {
                Some(p) => p
                    .publish(TwistStamped { header: Header::new(self.stamp(), &self.camera_frame), twist: Twist::of(u) })
                    .map_err(|e| format!("{e:?}")),
                None => Err("no twist publisher".into()),
            },
        }
    }

    /// Publishes zero velocity and marks no command valid.
    pub fn zero(&self) -> Result<(), String> {
        let mut v = self.valid_until.lock().map_err(|_| "the command lock is poisoned".to_string())?;
        *v = None;
        self.counters.zeros_sent.fetch_add(1, Ordering::Relaxed);
        self.publish(&vec![0.0; self.dof], &[0.0; 6])
    }

    /// One look of the watchdog: zero once the last command's validity has
    /// passed. True when it published.
    pub fn watch(&self) -> bool {
        let expired = self.valid_until.lock().is_ok_and(|v| v.is_some_and(|t| Instant::now() >= t));
        expired && self.zero().is_ok()
    }
}

/// Runs [`CommandOut::watch`] every millisecond until `stop`.
pub fn spawn_watchdog(out: Arc<CommandOut>, stop: Arc<AtomicBool>) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new().name("command-watchdog".into()).spawn(move || {
        while !stop.load(Ordering::SeqCst) {
            out.watch();
            std::thread::sleep(Duration::from_millis(1));
        }
    })
}

/// The image topic as a camera: each call takes the newest image that came
/// since the last, waiting up to `timeout`.
pub struct RosCamera {
    pub images: Subscription<Image>,
    pub timeout: Duration,
    pub stop: Arc<AtomicBool>,
    pub counters: Arc<Counters>,
    sequence: u64,
}

impl RosCamera {
    pub fn new(images: Subscription<Image>, timeout: Duration, stop: Arc<AtomicBool>, counters: Arc<Counters>) -> Self {
        Self { images, timeout, stop, counters, sequence: 0 }
    }
}

impl Camera for RosCamera {
    /// The frame is dated when it was taken from the topic: the loop's
    /// latency is then image received to command published.
    fn frame(&mut self) -> Result<Frame, CameraError> {
        let start = Instant::now();
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return Err(CameraError::Device { camera: "ros2", message: "stop requested".into() });
            }
            let mut newest = None;
            loop {
                match self.images.take() {
                    Ok(Some((img, _))) => newest = Some(img),
                    Ok(None) => break,
                    Err(e) => return Err(CameraError::Device { camera: "ros2", message: format!("reading the image topic: {e:?}") }),
                }
            }
            if let Some(img) = newest {
                let received = Instant::now();
                self.sequence += 1;
                self.counters.frames_received.fetch_add(1, Ordering::Relaxed);
                return dds::frame_of(&img, self.sequence, received).map_err(|message| CameraError::Device { camera: "ros2", message });
            }
            if start.elapsed() >= self.timeout {
                return Err(CameraError::Timeout { what: "an image on the image topic", after: self.timeout });
            }
            std::thread::sleep(POLL);
        }
    }
}

/// `/joint_states` and the command as an arm of the model's joints, read by
/// name (a `joint_state_broadcaster` may order them otherwise).
pub struct RosArm {
    pub states: Subscription<JointState>,
    pub out: Arc<CommandOut>,
    robot: Robot,
    names: Vec<String>,
    timeout: Duration,
    /// How long the first state may take.
    first_timeout: Duration,
    latest: Option<(ArmState, Instant)>,
    last_qd: Vec<f64>,
    sequence: u64,
    counters: Arc<Counters>,
}

impl RosArm {
    /// The arm of `robot`'s joints; a state older than `timeout` is stale,
    /// and the first may take `first_timeout` to come.
    pub fn new(
        states: Subscription<JointState>,
        out: Arc<CommandOut>,
        robot: Robot,
        timeout: Duration,
        first_timeout: Duration,
        counters: Arc<Counters>,
    ) -> Self {
        let names = robot.joint_names().iter().map(|n| n.to_string()).collect();
        let dof = robot.dof();
        Self { states, out, robot, names, timeout, first_timeout, latest: None, last_qd: vec![0.0; dof], sequence: 0, counters }
    }

    /// A `JointState` in the model's joint order: q_k (and qd_k, zero where
    /// the message has no velocities) of the entry named as joint k.
    pub fn reorder(names: &[String], js: &JointState) -> Result<(Vec<f64>, Vec<f64>), String> {
        let mut q = Vec::with_capacity(names.len());
        let mut qd = Vec::with_capacity(names.len());
        for n in names {
            let i =
                js.name.iter().position(|m| m == n).ok_or_else(|| format!("/joint_states has no joint `{n}` (it has {:?})", js.name))?;
            let p = *js.position.get(i).ok_or_else(|| format!("/joint_states has no position for `{n}`"))?;
            let v = js.velocity.get(i).copied().unwrap_or(0.0);
            if !(p.is_finite() && v.is_finite()) {
                return Err(format!("/joint_states: `{n}` at {p} rad, {v} rad/s"));
            }
            q.push(p);
            qd.push(v);
        }
        Ok((q, qd))
    }

    fn drain(&mut self) -> Result<(), ArmError> {
        loop {
            match self.states.take() {
                Ok(Some((js, _))) => {
                    let (q, qd) = Self::reorder(&self.names, &js)
                        .map_err(|e| ArmError::Io { context: "reading /joint_states", source: std::io::Error::other(e) })?;
                    self.sequence += 1;
                    self.counters.joint_states_received.fetch_add(1, Ordering::Relaxed);
                    let now = Instant::now();
                    let mut status = moment_servo_arm::ArmStatus { enabled: true, homed: true, connected: true, ..Default::default() };
                    status.command_active = self.out.valid_until.lock().is_ok_and(|v| v.is_some());
                    let state = ArmState {
                        sequence: self.sequence,
                        arm_time: Duration::ZERO,
                        host_time: now,
                        q_rad: q,
                        qd_rad_s: qd,
                        qd_out_rad_s: self.last_qd.clone(),
                        status,
                        counters: Default::default(),
                        last_command_latency: None,
                    };
                    self.latest = Some((state, now));
                }
                Ok(None) => return Ok(()),
                Err(e) => return Err(ArmError::Io { context: "reading /joint_states", source: std::io::Error::other(format!("{e:?}")) }),
            }
        }
    }
}

impl Arm for RosArm {
    fn joint_count(&self) -> usize {
        self.names.len()
    }

    /// The newest joint state; the first waits up to the timeout for one,
    /// and a state older than the timeout is an error (the stream stalled).
    fn state(&mut self) -> Result<ArmState, ArmError> {
        let start = Instant::now();
        loop {
            self.drain()?;
            match &self.latest {
                Some((s, at)) => {
                    let silent = at.elapsed();
                    if silent > self.timeout {
                        return Err(ArmError::LinkLost { silent_for: silent, timeout: self.timeout });
                    }
                    return Ok(s.clone());
                }
                None if start.elapsed() >= self.first_timeout => return Err(ArmError::NoState),
                None => std::thread::sleep(POLL),
            }
        }
    }

    fn command_joint_velocity(&mut self, qd_rad_s: &[f64], validity: Duration) -> Result<(), ArmError> {
        moment_servo_arm::check_joint_velocity(qd_rad_s, self.names.len())?;
        if validity.is_zero() {
            return Err(ArmError::BadValidity(validity));
        }
        let q = self.latest.as_ref().map(|(s, _)| DVector::from_column_slice(&s.q_rad)).ok_or(ArmError::NoState)?;
        // The camera's twist the joint velocities make: c_J(q) qd.
        let (_, j) = self.robot.jacobian_tip(&q);
        let u = j * DVector::from_column_slice(qd_rad_s);
        let u: [f64; 6] = std::array::from_fn(|k| u[k]);
        self.out
            .send(qd_rad_s, &u, validity)
            .map_err(|e| ArmError::Io { context: "publishing the command", source: std::io::Error::other(e) })?;
        self.last_qd = qd_rad_s.to_vec();
        Ok(())
    }

    fn stop(&mut self) -> Result<(), ArmError> {
        self.last_qd.iter_mut().for_each(|v| *v = 0.0);
        self.out.zero().map_err(|e| ArmError::Io { context: "publishing zero velocity", source: std::io::Error::other(e) })
    }
}

/// The servo's outputs on their topics, one step at a time: the features
/// and errors, the estimate and the truth, the twist (in joint velocity
/// mode; in twist mode it is the command), the target's estimated pose as
/// tf (`camera` -> `target_estimate`) and the annotated image (rgb8).
pub struct Outputs<'a> {
    pub features: Publisher<Float64MultiArray>,
    pub error: Publisher<Float64MultiArray>,
    pub estimate: Publisher<Float64MultiArray>,
    pub truth: Publisher<Float64MultiArray>,
    pub twist: Option<Publisher<TwistStamped>>,
    pub tf: Publisher<TfMessage>,
    pub annotated: Publisher<Image>,
    pub camera_frame: String,
    pub target: &'a Target,
    pub cam: moment_servo_core::camera::Intrinsics,
    pub feature_names: [&'static str; 6],
    pub w_t_o: nalgebra::Isometry3<f64>,
    pub start: Instant,
    pub published: u64,
}

impl StepSink for Outputs<'_> {
    fn step(&mut self, s: &Step, _image: Option<&GrayImage>, segmented: Option<&SegmentedImage>) -> Result<(), String> {
        let e = |x: &dyn std::fmt::Debug| format!("publishing the servo's outputs: {x:?}");
        let stamp = Time::from_nanos(u64::try_from(self.start.elapsed().as_nanos()).unwrap_or(u64::MAX));
        let header = Header::new(stamp, &self.camera_frame);
        let names = &self.feature_names;
        self.features.publish(run_msgs::features(names, &s.s.into(), &s.s_star.into())).map_err(|x| e(&x))?;
        self.error.publish(Float64MultiArray::labelled(&names.join(" "), s.e.iter().copied().collect())).map_err(|x| e(&x))?;
        self.estimate.publish(run_msgs::estimate(s.beta_est, s.gamma_est, s.z_est, &s.plane_est)).map_err(|x| e(&x))?;
        if self.w_t_o.translation.vector.iter().all(|v| v.is_finite()) {
            self.truth.publish(run_msgs::estimate(s.beta_true, s.gamma_true, s.z_true, &s.plane_true)).map_err(|x| e(&x))?;
        }
        if let Some(p) = &self.twist {
            let u: [f64; 6] = s.u.into();
            p.publish(TwistStamped { header: header.clone(), twist: Twist::of(&u) }).map_err(|x| e(&x))?;
        }
        if names[0] == "x_g"
            && let Some(p) = run_msgs::target_estimate(s.s[0], s.s[1], s.z_est, s.beta_est, s.gamma_est)
        {
            let t = TransformStamped { header: header.clone(), child_frame_id: "target_estimate".into(), transform: Transform::of(&p) };
            self.tf.publish(TfMessage { transforms: vec![t] }).map_err(|x| e(&x))?;
        }
        if let Some(g) = segmented {
            let c_t_o = s.b_t_c.inverse() * self.w_t_o;
            let img = crate::report::plots::annotate(&g.image, self.target, &self.cam, &c_t_o, g.centroid_px.map(|[u, v]| (u, v)));
            self.annotated.publish(run_msgs::rgb8(header, &img)).map_err(|x| e(&x))?;
        }
        self.published += 1;
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<String, String> {
        Ok(format!("ros2: the servo's outputs published for {} steps", self.published))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_states_are_read_by_name() {
        let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let js = JointState {
            name: vec!["c".into(), "a".into(), "b".into()],
            position: vec![3.0, 1.0, 2.0],
            velocity: vec![],
            ..JointState::default()
        };
        assert_eq!(RosArm::reorder(&names, &js).unwrap(), (vec![1.0, 2.0, 3.0], vec![0.0; 3]));
        let missing = JointState { name: vec!["a".into(), "b".into()], position: vec![1.0, 2.0], ..JointState::default() };
        assert!(RosArm::reorder(&names, &missing).unwrap_err().contains("`c`"));
        let nan = JointState { position: vec![f64::NAN, 1.0, 2.0], ..js };
        assert!(RosArm::reorder(&names, &nan).is_err());
    }
}
