//! The simulated cell on ROS 2 (`serve-sim --ros2`, feature `ros2`): the
//! rapier arm behind a velocity interface as ros2_control's
//! `forward_command_controller` gives it, and the scene's camera as a
//! camera driver publishes it. Each servo period T:
//!
//! 1. the newest joint velocity command (`std_msgs/Float64MultiArray`, the
//!    robot model's joint order) is taken; as the forward controller does,
//!    the last valid one holds until the next (it has no timeout); one of
//!    the wrong length or not finite is refused and zero is held;
//!    each joint's velocity saturates at the URDF's limit;
//! 2. physics runs one period under it ([`SimWorld::hold`]);
//! 3. `/joint_states` (positions and measured velocities, by name) is
//!    published, then the camera's frame at the arm's pose (the scene's
//!    realistic camera by default, mono8 or mono16) and its `CameraInfo`,
//!    all stamped with the cell's time since its start.
//!
//! For the stall test the camera can stop publishing after a time; the cell
//! then reports how long after its last image the first zero command came.

use super::camera::{SimImaging, render_frame, sim_camera_renderer};
use crate::report::ros2::camera_info;
use crate::ros2::dds::{self, Network};
use crate::ros2::msg::{CameraInfo, Float64MultiArray, Header, Image, JointState, Time};
use moment_servo_sim::render::RealisticCamera;
use moment_servo_sim::world::{SimConfig, SimWorld};
use moment_servo_vision::sensor::CameraModel;
use moment_servo_workbench::resolve::{self, Imaging};
use moment_servo_workbench::scene::Scene;
use nalgebra::DVector;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The cell's settings.
#[derive(Debug, Clone)]
pub struct Ros2CellConfig {
    pub net: Network,
    pub image_topic: String,
    pub camera_info_topic: String,
    pub joint_states_topic: String,
    pub joint_command_topic: String,
    pub camera_frame: String,
    pub image_qos: dds::ImageQos,
    pub ideal_camera: bool,
    pub supersample: u32,
    /// Serve this long at most.
    pub duration: Duration,
    /// The camera stops publishing after this long (the stall test).
    pub camera_stops_after: Option<Duration>,
    /// Where the arm starts: the scene's initial configuration, or its desired one.
    pub start: super::Start,
}

/// What the cell did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ros2CellReport {
    pub periods: u64,
    pub frames_published: u64,
    pub commands_received: u64,
    pub commands_refused: u64,
    /// Commands with a nonzero velocity.
    pub moving_commands: u64,
    /// With the camera stopped: from its last image to the first zero
    /// command received after it, seconds.
    pub zero_after_stall_s: Option<f64>,
    /// The velocity held at the end was zero (no command, or a zero one last).
    pub ends_at_rest: bool,
    /// The largest period overrun (the work of a period past T), seconds.
    pub max_overrun_s: f64,
    /// Where the camera truly ended, against the scene's desired view.
    pub truth: Option<super::ServeReport>,
}

/// Errors of the cell.
#[derive(Debug, thiserror::Error)]
pub enum Ros2CellError {
    #[error(transparent)]
    Dds(#[from] dds::DdsError),
    #[error("the simulation: {0}")]
    Sim(#[from] moment_servo_sim::world::SimError),
    #[error("the camera: {0}")]
    Render(#[from] moment_servo_sim::render::RenderError),
    #[error("publishing {topic}: {reason}")]
    Publish { topic: String, reason: String },
}

/// A command as the velocity held: `data` when it has one finite value per
/// joint, each saturated at its limit, |qd_k| <= qd_max_k; `None` otherwise.
pub fn held_velocity(data: &[f64], limits: &[f64]) -> Option<Vec<f64>> {
    (data.len() == limits.len() && data.iter().all(|v| v.is_finite()))
        .then(|| data.iter().zip(limits).map(|(v, l)| v.clamp(-l, *l)).collect())
}

/// Serves `scene` on ROS 2 until `stop` or `cfg.duration`.
pub fn serve(scene: &Scene, cfg: &Ros2CellConfig, stop: &AtomicBool) -> Result<Ros2CellReport, Ros2CellError> {
    let mut world = SimWorld::for_scene(scene, SimConfig::default())?;
    if cfg.start == super::Start::Desired {
        world.set_configuration(&scene.desired.q)?;
    }
    let period = Duration::from_secs_f64(scene.period_s);
    let steps = (scene.period_s / world.config.physics_dt_s).round().max(1.0) as usize;
    let (imaging, distortion) = match resolve::camera_model(scene, Imaging::Cpu, cfg.ideal_camera) {
        CameraModel::Realistic(m) => {
            let d = m.distortion;
            (
                SimImaging::Realistic(Box::new(RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target)?)),
                [d.k1, d.k2, d.p1, d.p2, d.k3],
            )
        }
        CameraModel::Ideal => (SimImaging::Ideal(Box::new(sim_camera_renderer(scene.camera, cfg.supersample)?)), [0.0; 5]),
    };
    let mut node = dds::node("moment_servo_sim", &cfg.net)?;
    let image_pub = dds::publisher::<Image>(&mut node, &cfg.image_topic, cfg.image_qos.profile())?;
    let info_pub = dds::publisher::<CameraInfo>(&mut node, &cfg.camera_info_topic, dds::reliable())?;
    let js_pub = dds::publisher::<JointState>(&mut node, &cfg.joint_states_topic, dds::reliable())?;
    let cmd_sub = dds::subscription::<Float64MultiArray>(&mut node, &cfg.joint_command_topic, dds::reliable())?;
    let names: Vec<String> = world.robot.joint_names().iter().map(|n| n.to_string()).collect();
    let limits: Vec<f64> = world.robot.limits().iter().map(|l| l.velocity).collect();
    let dof = names.len();
    let publish_err = |topic: &str| {
        let topic = topic.to_string();
        move |e: &dyn std::fmt::Debug| Ros2CellError::Publish { topic: topic.clone(), reason: format!("{e:?}") }
    };
    let mut qd = vec![0.0; dof];
    let mut report = Ros2CellReport::default();
    let mut last_image: Option<Instant> = None;
    let mut camera_on = true;
    let start = Instant::now();
    let mut k: u32 = 0;
    while !stop.load(Ordering::SeqCst) && start.elapsed() < cfg.duration {
        let period_start = Instant::now();
        loop {
            match cmd_sub.take() {
                Ok(Some((cmd, _))) => {
                    report.commands_received += 1;
                    match held_velocity(&cmd.data, &limits) {
                        Some(v) => qd = v,
                        None => {
                            report.commands_refused += 1;
                            qd = vec![0.0; dof];
                        }
                    }
                    let zero = qd.iter().all(|v| *v == 0.0);
                    report.moving_commands += u64::from(!zero);
                    if zero
                        && !camera_on
                        && report.zero_after_stall_s.is_none()
                        && let Some(t) = last_image
                    {
                        report.zero_after_stall_s = Some(t.elapsed().as_secs_f64());
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(Ros2CellError::Publish { topic: cfg.joint_command_topic.clone(), reason: format!("reading: {e:?}") }),
            }
        }
        world.hold(&DVector::from_column_slice(&qd), steps)?;
        let stamp = Time::from_nanos(u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX));
        let s = world.joint_state();
        let js = JointState {
            header: Header::new(stamp, ""),
            name: names.clone(),
            position: s.q.iter().copied().collect(),
            velocity: s.qd.iter().copied().collect(),
            effort: Vec::new(),
        };
        js_pub.publish(js).map_err(|e| publish_err(&cfg.joint_states_topic)(&e))?;
        camera_on = cfg.camera_stops_after.is_none_or(|t| start.elapsed() < t);
        if camera_on {
            let c_t_o = world.c_t_o();
            if let Some(frame) = render_frame(&imaging, &scene.target, &[c_t_o], u64::from(k) + 1, Instant::now()) {
                let header = Header::new(stamp, &cfg.camera_frame);
                image_pub.publish(dds::image_of(&frame, header.clone())).map_err(|e| publish_err(&cfg.image_topic)(&e))?;
                info_pub.publish(camera_info(header, &scene.camera, distortion)).map_err(|e| publish_err(&cfg.camera_info_topic)(&e))?;
                report.frames_published += 1;
                last_image = Some(Instant::now());
            }
        }
        report.periods += 1;
        k += 1;
        let next = start + period * k;
        let now = Instant::now();
        report.max_overrun_s = report.max_overrun_s.max(now.saturating_duration_since(period_start + period).as_secs_f64());
        std::thread::sleep(next.saturating_duration_since(now));
    }
    report.ends_at_rest = qd.iter().all(|v| *v == 0.0);
    report.truth = Some(super::ServeReport::of(scene, &world, cfg.start, start.elapsed().as_secs_f64()));
    Ok(report)
}

/// Runs [`serve`] with a stop flag set by Ctrl-C.
pub fn serve_until_stopped(scene: &Scene, cfg: &Ros2CellConfig) -> anyhow::Result<Ros2CellReport> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))?;
    Ok(serve(scene, cfg, &stop)?)
}

#[cfg(test)]
mod tests {
    use super::held_velocity;

    #[test]
    fn commands_saturate_and_bad_ones_are_refused() {
        assert_eq!(held_velocity(&[0.5, -3.0], &[1.0, 2.0]), Some(vec![0.5, -2.0]));
        assert_eq!(held_velocity(&[0.5], &[1.0, 2.0]), None);
        assert_eq!(held_velocity(&[f64::NAN, 0.0], &[1.0, 2.0]), None);
    }
}
