//! The rapier world: the arm (from its URDF, as one multibody with a motor on
//! every joint), gravity, the table and the target card, stepped at 1 kHz
//! under the 50 ms control period.
//!
//! Frames: w the world (the table top, z up), b the robot base, c the camera,
//! o the target. rapier runs in f32; everything this module hands out is f64.
//!
//! The joint state always comes from rapier (the multibody's coordinates and
//! velocities after each step), never from integrating the commands.
//!
//! Joint servo (what runs between two control ticks, like a real arm's joint
//! controller): the command is a joint velocity qd_cmd held for the control
//! period. Each joint follows a reference q_ref that advances by qd_cmd dt
//! each physics step; rapier's joint motor gets the velocity feed-forward
//! qd_cmd and the position correction toward q_ref, with a stiff, critically
//! damped PD (acceleration-based, so the gains do not depend on the link
//! inertias) and the URDF effort limit as the most torque it may use. A pure
//! velocity motor would let gravity and the velocity changes at each tick
//! leave errors that add up; the position term removes them, so the camera
//! goes where the integrated command says (to ~1e-5 rad per joint). q_ref is
//! kept within the joint range and within [`MAX_FOLLOWING_ERROR_RAD`] of the
//! measured position, so a blocked joint does not wind the reference up.
//! The default gains make an idealized, very stiff position-controlled arm
//! (tracking to micrometres, far better than a real PUMA); soften
//! [`ServoGains`] to study servo lag.

mod convert;
mod plant;

pub use plant::RobotPlant;

pub use convert::{iso_from_pose, pose_from_iso};

use moment_servo_core::robot::{Robot, RobotError};
use moment_servo_workbench::scene::Scene;
use nalgebra::{DVector, Isometry3};
use rapier3d::dynamics::{JointAxis, Multibody, MultibodyIndex, RigidBodyBuilder, RigidBodyHandle};
use rapier3d::geometry::{ColliderBuilder, ColliderHandle};
use rapier3d::math::Vector;
use rapier3d::pipeline::PhysicsWorld;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use std::path::Path;
use thiserror::Error;

/// Largest distance the joint reference may run ahead of the measured joint, rad.
pub const MAX_FOLLOWING_ERROR_RAD: f64 = 0.05;

/// Errors of the simulation.
#[derive(Debug, Error)]
pub enum SimError {
    #[error(transparent)]
    Robot(#[from] RobotError),
    #[error("scene {path}: {source}")]
    Scene { path: String, source: Box<SimError> },
    #[error("URDF {path}: link `{link}` has no rigid body in the rapier world")]
    MissingBody { path: String, link: String },
    #[error("URDF {path}: joint `{joint}` is not a one-axis multibody joint in rapier")]
    BadJoint { path: String, joint: String },
    #[error("URDF {path}: joint `{joint}` moves no mass (link `{link}` and all beyond it weigh 0 kg): rapier cannot simulate it")]
    Massless { path: String, joint: String, link: String },
    #[error("sim setting `{field}` must be {expected}, got {value}")]
    BadSetting { field: &'static str, expected: &'static str, value: f64 },
}

/// The joint servo gains (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoGains {
    /// Position gain, 1/s^2 (acceleration per radian of error).
    pub stiffness: f64,
    /// Velocity gain, 1/s.
    pub damping: f64,
}

impl Default for ServoGains {
    /// omega = sqrt(1e7) = 3162 rad/s, critically damped (damping = 2 omega):
    /// gravity sags a joint by ~1e-5 rad; rapier solves the PD implicitly, so
    /// omega dt = 3 at 1 kHz is stable.
    fn default() -> Self {
        Self { stiffness: 1.0e7, damping: 6.325e3 }
    }
}

/// Settings of the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Physics step, s (1 ms: 1 kHz).
    pub physics_dt_s: f64,
    /// Control period, s (50 ms); a whole number of physics steps.
    pub control_period_s: f64,
    /// Gravity in the world frame, m/s^2.
    pub gravity: [f64; 3],
    pub servo: ServoGains,
    /// rapier's solver iterations per step.
    pub solver_iterations: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { physics_dt_s: 1e-3, control_period_s: 0.05, gravity: [0.0, 0.0, -9.81], servo: ServoGains::default(), solver_iterations: 1 }
    }
}

impl SimConfig {
    /// Physics steps per control period.
    pub fn steps_per_period(&self) -> usize {
        (self.control_period_s / self.physics_dt_s).round() as usize
    }

    fn validate(&self) -> Result<(), SimError> {
        let pos = |field, value: f64| {
            if value.is_finite() && value > 0.0 { Ok(()) } else { Err(SimError::BadSetting { field, expected: "finite and > 0", value }) }
        };
        pos("physics_dt_s", self.physics_dt_s)?;
        pos("control_period_s", self.control_period_s)?;
        pos("servo.stiffness", self.servo.stiffness)?;
        pos("servo.damping", self.servo.damping)?;
        let ratio = self.control_period_s / self.physics_dt_s;
        if (ratio - ratio.round()).abs() > 1e-9 || ratio.round() < 1.0 {
            return Err(SimError::BadSetting {
                field: "control_period_s",
                expected: "a whole number of physics steps",
                value: self.control_period_s,
            });
        }
        for (i, g) in self.gravity.iter().enumerate() {
            if !g.is_finite() {
                return Err(SimError::BadSetting { field: ["gravity[0]", "gravity[1]", "gravity[2]"][i], expected: "finite", value: *g });
            }
        }
        Ok(())
    }
}

/// The static things on the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Props {
    /// Pose of the target frame o in the world; the target card lies behind
    /// its face z_o = 0 (z_o points into the card).
    pub w_t_o: Isometry3<f64>,
    /// Half sizes of the target card, m (x, y, thickness/2).
    pub card_half_extents_m: [f64; 3],
    /// Half sizes of the table top, m; its top face is the plane z_w = 0,
    /// centred on the world origin.
    pub table_half_extents_m: [f64; 3],
}

impl Default for Props {
    fn default() -> Self {
        Self { w_t_o: Isometry3::identity(), card_half_extents_m: [0.05, 0.05, 0.001], table_half_extents_m: [0.6, 0.6, 0.02] }
    }
}

/// Measured joint positions and velocities (from rapier), rad and rad/s.
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    pub q: DVector<f64>,
    pub qd: DVector<f64>,
}

/// Where one actuated joint lives in rapier.
#[derive(Debug, Clone, Copy)]
struct JointSlot {
    /// Multibody link id of the joint's child link.
    link_id: usize,
}

/// The simulated arm, table and target.
pub struct SimWorld {
    /// The rapier world (public: read it, but move the arm through the methods).
    pub world: PhysicsWorld,
    /// The f64 model of the same URDF, chain to the camera.
    pub robot: Robot,
    pub config: SimConfig,
    pub props: Props,
    /// Pose of the robot base in the world.
    pub w_t_b: Isometry3<f64>,
    multibody: MultibodyIndex,
    slots: Vec<JointSlot>,
    /// Rigid body of each URDF link (`None` for links rapier merged away).
    link_bodies: Vec<Option<RigidBodyHandle>>,
    /// The joint reference q_ref and the held command qd_cmd.
    q_ref: DVector<f64>,
    qd_cmd: DVector<f64>,
    /// Joint velocities over the last physics step, (q_k - q_(k-1)) / dt, as
    /// an encoder-based drive measures them. (Not the multibody's own joint
    /// velocities: rapier leaves those at their last values once the arm
    /// rests, measured 0.013 rad/s on a joint that moved < 1e-5 rad in 0.2 s.)
    qd_meas: DVector<f64>,
    time_s: f64,
    /// The table's and the card's colliders (what [`SimWorld::clearance`] measures against).
    obstacles: [ColliderHandle; 2],
}

/// The smallest distance between the moving arm and the table or the card.
#[derive(Debug, Clone, PartialEq)]
pub struct Clearance {
    /// Metres; 0 when they touch or overlap.
    pub distance_m: f64,
    /// The URDF link that comes closest.
    pub link: String,
    /// `table` or `card`.
    pub obstacle: &'static str,
}

impl SimWorld {
    /// The world of a scene with the arm at its initial pose.
    pub fn for_scene(scene: &Scene, config: SimConfig) -> Result<Self, SimError> {
        let in_scene = |source| SimError::Scene { path: scene.shown(), source: Box::new(source) };
        let props = Props { w_t_o: scene.w_t_o, ..Props::default() };
        let config = SimConfig { control_period_s: scene.period_s, ..config };
        let mut sim =
            Self::from_urdf_text(&scene.urdf_text, &scene.urdf, scene.robot.tip_name(), scene.w_t_b, props, config).map_err(in_scene)?;
        sim.set_configuration(&scene.initial.q).map_err(in_scene)?;
        Ok(sim)
    }

    /// Builds the world: the URDF at `urdf` (its chain ending at link `tip`,
    /// the camera) with its root fixed at `w_t_b`, the table and the target
    /// card of `props`; the arm at q = 0 and at rest.
    pub fn new(urdf: &Path, tip: &str, w_t_b: Isometry3<f64>, props: Props, config: SimConfig) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(urdf).map_err(|e| RobotError::Io { path: urdf.display().to_string(), source: e })?;
        Self::from_urdf_text(&text, urdf, tip, w_t_b, props, config)
    }

    /// [`SimWorld::new`] from the URDF's text; `urdf` names it in errors and
    /// its directory anchors mesh paths.
    pub fn from_urdf_text(
        text: &str,
        urdf: &Path,
        tip: &str,
        w_t_b: Isometry3<f64>,
        props: Props,
        config: SimConfig,
    ) -> Result<Self, SimError> {
        config.validate()?;
        let robot = Robot::new(moment_servo_core::robot::RobotModel::from_urdf_str(text, &urdf.display().to_string())?, tip)?;
        let source = robot.model.source.clone();
        // Every actuated joint must move some mass, or the multibody's mass
        // matrix is singular.
        let m = &robot.model;
        for &ji in &robot.actuated {
            let j = &m.joints[ji];
            let beyond: f64 =
                m.links.iter().enumerate().filter(|&(l, _)| l == j.child || m.path_to(l).contains(&ji)).map(|(_, link)| link.mass_kg).sum();
            if !(beyond > 0.0) {
                return Err(SimError::Massless { path: source.clone(), joint: j.name.clone(), link: m.links[j.child].name.clone() });
            }
        }
        let parsed = rapier3d_urdf::urdf_rs::read_from_string(text)
            .map_err(|e| RobotError::Malformed { path: source.clone(), message: e.to_string() })?;

        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            shift: pose_from_iso(&w_t_b),
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let mesh_dir = urdf.parent().unwrap_or(Path::new("."));
        let urdf_robot = UrdfRobot::from_robot(&parsed, options, mesh_dir);
        let link_index: Vec<usize> = urdf_robot.links.iter().map(|l| l.urdf_link_index).collect();

        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(config.gravity[0] as f32, config.gravity[1] as f32, config.gravity[2] as f32);
        world.integration_parameters.dt = config.physics_dt_s as f32;
        world.integration_parameters.num_solver_iterations = config.solver_iterations.max(1);

        let handles = urdf_robot.insert_using_multibody_joints(
            &mut world.bodies,
            &mut world.colliders,
            &mut world.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let mut link_bodies = vec![None; robot.model.links.len()];
        for (k, h) in handles.links.iter().enumerate() {
            link_bodies[link_index[k]] = Some(h.body);
        }

        // Table and target card: fixed bodies.
        let t = props.table_half_extents_m;
        let table = RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -t[2] as f32)).build();
        let table_h = world.bodies.insert(table);
        let table_c = ColliderBuilder::cuboid(t[0] as f32, t[1] as f32, t[2] as f32).build();
        let table_c = world.colliders.insert_with_parent(table_c, table_h, &mut world.bodies);
        let c = props.card_half_extents_m;
        let card_pose = props.w_t_o * nalgebra::Translation3::new(0.0, 0.0, c[2]);
        let card = RigidBodyBuilder::fixed().pose(pose_from_iso(&card_pose)).build();
        let card_h = world.bodies.insert(card);
        let card_c = ColliderBuilder::cuboid(c[0] as f32, c[1] as f32, c[2] as f32).build();
        let card_c = world.colliders.insert_with_parent(card_c, card_h, &mut world.bodies);

        // The actuated joints' multibody links.
        let mut slots = Vec::with_capacity(robot.dof());
        let mut multibody = None;
        for &ji in &robot.actuated {
            let j = &robot.model.joints[ji];
            let child = &robot.model.links[j.child];
            let body = link_bodies[j.child].ok_or_else(|| SimError::MissingBody { path: source.clone(), link: child.name.clone() })?;
            let link = world
                .multibody_joints
                .rigid_body_link(body)
                .copied()
                .ok_or_else(|| SimError::BadJoint { path: source.clone(), joint: j.name.clone() })?;
            multibody = Some(link.multibody);
            slots.push(JointSlot { link_id: link.id });
        }
        let multibody = multibody.ok_or_else(|| SimError::BadJoint { path: source.clone(), joint: "(none)".into() })?;
        {
            let mb = world
                .multibody_joints
                .get_multibody_mut(multibody)
                .ok_or_else(|| SimError::BadJoint { path: source.clone(), joint: "(multibody)".into() })?;
            for (slot, &ji) in slots.iter().zip(&robot.actuated) {
                let link = mb
                    .link(slot.link_id)
                    .ok_or_else(|| SimError::BadJoint { path: source.clone(), joint: robot.model.joints[ji].name.clone() })?;
                if link.joint().ndofs() != 1 {
                    return Err(SimError::BadJoint { path: source.clone(), joint: robot.model.joints[ji].name.clone() });
                }
            }
            // The servo alone sets the joints' dynamics: no extra joint damping.
            mb.damping_mut().fill(0.0);
        }

        let n = robot.dof();
        let mut sim = Self {
            world,
            robot,
            config,
            props,
            w_t_b,
            multibody,
            slots,
            link_bodies,
            q_ref: DVector::zeros(n),
            qd_cmd: DVector::zeros(n),
            qd_meas: DVector::zeros(n),
            time_s: 0.0,
            obstacles: [table_c, card_c],
        };
        // The zero configuration, or where a joint's range excludes 0 (the
        // FR3's joints 4 and 6) the nearest end of that range.
        let q0 = sim.robot.clamp_to_limits(&DVector::zeros(n));
        sim.set_configuration(&q0)?;
        Ok(sim)
    }

    fn mb(&self) -> &Multibody {
        &self.world.multibody_joints[self.multibody]
    }

    /// Simulated time since the world was built, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The measured joint state, read from rapier's multibody.
    pub fn joint_state(&self) -> JointState {
        JointState { q: self.joint_positions(), qd: self.qd_meas.clone() }
    }

    /// The joint angles read from the multibody.
    fn joint_positions(&self) -> DVector<f64> {
        let mb = self.mb();
        let mut q = DVector::zeros(self.slots.len());
        for (i, s) in self.slots.iter().enumerate() {
            if let Some(link) = mb.link(s.link_id) {
                q[i] = link.joint().coords()[3] as f64; // the free angular axis, AngX
            }
        }
        q
    }

    /// Places the arm at `q` (within the limits) at rest: the reference and
    /// the command are reset too. For setting up a task, not for control.
    pub fn set_configuration(&mut self, q: &DVector<f64>) -> Result<(), SimError> {
        self.robot.check_limits(q)?;
        let now = self.joint_state().q;
        let slots = self.slots.clone();
        let mb = self
            .world
            .multibody_joints
            .get_multibody_mut(self.multibody)
            .ok_or_else(|| SimError::BadJoint { path: self.robot.model.source.clone(), joint: "(multibody)".into() })?;
        let mut disp = vec![0.0f32; mb.ndofs()];
        for (i, s) in slots.iter().enumerate() {
            if let Some(link) = mb.link(s.link_id) {
                disp[link.assembly_id()] = (q[i] - now[i]) as f32;
            }
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&self.world.bodies, true);
        mb.update_rigid_bodies(&mut self.world.bodies, true);
        for s in &slots {
            if let Some(rb) = mb.link(s.link_id).and_then(|l| self.world.bodies.get_mut(l.rigid_body_handle())) {
                rb.set_linvel(Vector::ZERO, true);
                rb.set_angvel(Vector::ZERO, true);
            }
        }
        self.q_ref = self.joint_state().q;
        self.qd_cmd = DVector::zeros(q.len());
        self.qd_meas = DVector::zeros(q.len());
        Ok(())
    }

    /// One physics step (1 ms) with the held command.
    pub fn step_physics(&mut self) {
        let dt = self.config.physics_dt_s;
        let state = self.joint_state();
        let (k, c) = (self.config.servo.stiffness as f32, self.config.servo.damping as f32);
        let limits: Vec<_> = self.robot.limits().to_vec();
        let slots = self.slots.clone();
        if let Some(mb) = self.world.multibody_joints.get_multibody_mut(self.multibody) {
            for (i, s) in slots.iter().enumerate() {
                let l = &limits[i];
                // Keep the reference within reach of the joint and inside the range.
                let r =
                    self.q_ref[i].clamp(state.q[i] - MAX_FOLLOWING_ERROR_RAD, state.q[i] + MAX_FOLLOWING_ERROR_RAD).clamp(l.lower, l.upper);
                self.q_ref[i] = r;
                if let Some(link) = mb.link_mut(s.link_id) {
                    let data = &mut link.joint.data;
                    data.set_motor(JointAxis::AngX, r as f32, self.qd_cmd[i] as f32, k, c);
                    data.set_motor_max_force(JointAxis::AngX, l.effort as f32);
                }
            }
        }
        self.world.step();
        self.qd_meas = (self.joint_positions() - &state.q) / dt;
        for (i, l) in limits.iter().enumerate() {
            self.q_ref[i] = (self.q_ref[i] + self.qd_cmd[i] * dt).clamp(l.lower, l.upper);
        }
        self.time_s += dt;
    }

    /// Holds the joint velocity command `qd_cmd` (rad/s, each within its
    /// velocity limit, else an error naming the joint) for one control period
    /// (50 physics steps) and returns the joint state measured at its end.
    pub fn step_control_period(&mut self, qd_cmd: &DVector<f64>) -> Result<JointState, SimError> {
        self.hold(qd_cmd, self.config.steps_per_period())
    }

    /// Holds the joint velocity command `qd_cmd` (checked as by
    /// [`SimWorld::step_control_period`]) for `steps` physics steps and
    /// returns the joint state measured at their end (the arm server's
    /// driver holds each command for one 2 ms servo cycle).
    pub fn hold(&mut self, qd_cmd: &DVector<f64>, steps: usize) -> Result<JointState, SimError> {
        self.robot.check_configuration(qd_cmd)?;
        for (i, l) in self.robot.limits().iter().enumerate() {
            if qd_cmd[i].abs() > l.velocity * (1.0 + 1e-9) {
                return Err(
                    RobotError::VelocityLimit { joint: self.robot.joint_names()[i].into(), value: qd_cmd[i], limit: l.velocity }.into()
                );
            }
        }
        self.qd_cmd.copy_from(qd_cmd);
        for _ in 0..steps {
            self.step_physics();
        }
        Ok(self.joint_state())
    }

    /// The camera pose in the world, w_T_c = w_T_b b_T_c(q) with q the
    /// measured joint state (f64 FK of rapier's joint coordinates).
    pub fn w_t_c(&self) -> Isometry3<f64> {
        self.w_t_b * self.robot.fk(&self.joint_state().q)
    }

    /// The target's pose in the camera frame, c_T_o = w_T_c^-1 w_T_o: what a
    /// [`moment_servo_core::source::MomentSource`] takes to image the target.
    pub fn c_t_o(&self) -> Isometry3<f64> {
        self.w_t_c().inverse() * self.props.w_t_o
    }

    /// The camera's view of `target` at the simulated state: its raw moments
    /// up to `order` from `source` (the exact polygon camera, or a renderer)
    /// at [`SimWorld::c_t_o`].
    pub fn moments(
        &self,
        source: &dyn moment_servo_core::source::MomentSource,
        target: &moment_servo_core::target::Target,
        order: usize,
    ) -> Result<moment_servo_core::moments::Moments, moment_servo_core::source::SourceError> {
        source.moments(target, &self.c_t_o(), order)
    }

    /// The pose rapier holds for URDF link `name`, in the world (f32 widened).
    /// `None` for a link rapier merged into its parent (a massless, shapeless
    /// link on a fixed joint, such as `flange`).
    pub fn link_pose_rapier(&self, name: &str) -> Option<Isometry3<f64>> {
        let i = self.robot.model.link_index(name)?;
        let h = self.link_bodies[i]?;
        self.world.bodies.get(h).map(|rb| iso_from_pose(rb.position()))
    }

    /// The camera body's pose as rapier holds it, in the world.
    pub fn w_t_c_rapier(&self) -> Option<Isometry3<f64>> {
        self.link_pose_rapier(self.robot.tip_name())
    }

    /// Number of contact pairs with an active contact that touch the arm.
    pub fn arm_contacts(&self) -> usize {
        let arm: Vec<RigidBodyHandle> = self.link_bodies.iter().flatten().copied().collect();
        self.world
            .narrow_phase
            .contact_pairs()
            .filter(|p| p.has_any_active_contact())
            .filter(|p| {
                let b = |c: ColliderHandle| self.world.colliders.get(c).and_then(|c| c.parent());
                b(p.collider1).is_some_and(|h| arm.contains(&h)) || b(p.collider2).is_some_and(|h| arm.contains(&h))
            })
            .count()
    }

    /// The arm's clearance: min over the collision shapes S_l of every link
    /// that moves (the URDF's `<collision>` geometry; the base, mounted on
    /// the table, is left out) and over the table and the card O of
    /// d(S_l, O) = min |p - q|, p in S_l, q in O (parry's GJK distance
    /// between convex shapes; 0 when they touch or overlap). Positions are
    /// each body's pose composed with the collider's pose on it, so the
    /// measure holds right after [`SimWorld::set_configuration`] too.
    /// `None` when the arm has no collision geometry.
    pub fn clearance(&self) -> Option<Clearance> {
        let root = self.robot.model.root;
        let mut best: Option<Clearance> = None;
        for (li, body) in self.link_bodies.iter().enumerate() {
            let Some(h) = *body else { continue };
            if li == root {
                continue;
            }
            let Some(rb) = self.world.bodies.get(h) else { continue };
            for &ch in rb.colliders() {
                let Some(c) = self.world.colliders.get(ch) else { continue };
                let pose = match c.position_wrt_parent() {
                    Some(rel) => *rb.position() * *rel,
                    None => *c.position(),
                };
                for (name, &oh) in ["table", "card"].into_iter().zip(&self.obstacles) {
                    let Some(o) = self.world.colliders.get(oh) else { continue };
                    let Ok(d) = rapier3d::parry::query::distance(&pose, c.shape(), o.position(), o.shape()) else { continue };
                    let d = (d.distance as f64).max(0.0);
                    if best.as_ref().is_none_or(|b| d < b.distance_m) {
                        best = Some(Clearance { distance_m: d, link: self.robot.model.links[li].name.clone(), obstacle: name });
                    }
                }
            }
        }
        best
    }
}
