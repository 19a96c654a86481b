//! The simulator's camera on a real arm's joints: for an arm whose own
//! simulator has no camera (franka-sim's MuJoCo FR3), the camera images the
//! scene's target from where forward kinematics of the joints the driver
//! reports puts it, c_T_o = b_T_c(q)^-1 b_T_o, each reading stamped with the
//! host's clock so a frame can be captured in the past. The driver is
//! wrapped ([`JointCamera`]), so the arm server serves the arm unchanged.

use super::ServeSimError;
use super::camera::{CameraTiming, PoseHistory, SimCameraHandle, SimImaging, sim_camera_renderer, spawn_sim_camera};
use moment_servo_core::robot::Robot;
use moment_servo_link::driver::{DriverError, JointDriver, JointReading};
use moment_servo_sim::render::RealisticCamera;
use moment_servo_sim::render::SERVO_SUPERSAMPLE;
use moment_servo_sim::world::{SimConfig, SimWorld};
use moment_servo_vision::sensor::CameraModel;
use moment_servo_workbench::resolve::{self, Imaging};
use moment_servo_workbench::scene::Scene;
use nalgebra::{DVector, Isometry3};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A driver whose every reading also moves the camera.
pub struct JointCamera<D> {
    pub inner: D,
    robot: Robot,
    b_t_o: Isometry3<f64>,
    history: Arc<Mutex<PoseHistory>>,
}

impl<D: JointDriver> JointDriver for JointCamera<D> {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }
    fn period(&self) -> Duration {
        self.inner.period()
    }
    /// The inner reading; its q gives the camera's pose b_T_c(q)^-1 b_T_o at the host's now.
    fn read(&mut self) -> Result<JointReading, DriverError> {
        let r = self.inner.read()?;
        if r.q_rad.len() == self.robot.dof() {
            let c_t_o = self.robot.fk(&DVector::from_column_slice(&r.q_rad)).inverse() * self.b_t_o;
            if let Ok(mut h) = self.history.lock() {
                h.push(Instant::now(), c_t_o);
            }
        }
        Ok(r)
    }
    fn write_velocity(&mut self, qd_rad_s: &[f64]) -> Result<(), DriverError> {
        self.inner.write_velocity(qd_rad_s)
    }
    fn home(&mut self) -> Result<(), DriverError> {
        self.inner.home()
    }
}

/// Wraps `driver` and serves the scene's camera (its camera model, or the
/// ideal one with `ideal_camera`) at `bind`, on the poses of the driver's
/// readings; until the first reading, at the scene's initial pose.
pub fn joint_camera<D: JointDriver>(
    driver: D,
    scene: &Scene,
    bind: SocketAddr,
    ideal_camera: bool,
) -> Result<(JointCamera<D>, SimCameraHandle), ServeSimError> {
    let world = Arc::new(Mutex::new(SimWorld::for_scene(scene, SimConfig::default())?));
    let timing = CameraTiming::default();
    let history = Arc::new(Mutex::new(PoseHistory::new(timing.latency + timing.jitter + Duration::from_secs(1))));
    let imaging = match resolve::camera_model(scene, Imaging::Cpu, ideal_camera) {
        CameraModel::Realistic(m) => SimImaging::Realistic(Box::new(RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target)?)),
        CameraModel::Ideal => SimImaging::Ideal(Box::new(sim_camera_renderer(scene.camera, SERVO_SUPERSAMPLE)?)),
    };
    let camera = spawn_sim_camera(world, history.clone(), scene.target.clone(), imaging, timing, bind)?;
    let b_t_o = scene.w_t_b.inverse() * scene.w_t_o;
    Ok((JointCamera { inner: driver, robot: scene.robot.clone(), b_t_o, history }, camera))
}
