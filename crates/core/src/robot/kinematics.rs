//! f64 forward kinematics and geometric Jacobians of the serial chain from the
//! root link (base frame b) to a tip link (the camera frame c).

use super::RobotError;
use super::model::{JointKind, JointLimits, RobotModel};
use nalgebra::{DMatrix, DVector, Isometry3, Unit, UnitQuaternion, Vector3};
use std::path::Path;

/// One element of the chain: a fixed transform, then (for an actuated joint)
/// a rotation by q_i about `axis`.
#[derive(Debug, Clone, PartialEq)]
struct ChainStep {
    origin: Isometry3<f64>,
    /// (index into q, unit axis in the joint frame), `None` for a fixed joint.
    actuated: Option<(usize, Unit<Vector3<f64>>)>,
}

/// A robot as the controller sees it: the validated model, the serial chain
/// from its root (base frame b) to `tip` (usually the camera frame c), and the
/// chain's actuated joints in order, q = (q_1 .. q_n).
#[derive(Debug, Clone)]
pub struct Robot {
    pub model: RobotModel,
    /// Index of the tip link in `model.links`.
    pub tip: usize,
    /// Indices (into `model.joints`) of the actuated joints, root to tip.
    pub actuated: Vec<usize>,
    chain: Vec<ChainStep>,
    limits: Vec<JointLimits>,
}

impl Robot {
    /// Reads a URDF and builds the chain to the link called `tip`.
    pub fn from_urdf_file(path: &Path, tip: &str) -> Result<Self, RobotError> {
        Self::new(RobotModel::from_urdf_file(path)?, tip)
    }

    /// The chain of `model` from its root to the link called `tip`. Errors if
    /// there is no such link, or if a movable joint lies off that chain (it
    /// would be a degree of freedom the controller cannot see).
    pub fn new(model: RobotModel, tip: &str) -> Result<Self, RobotError> {
        let tip_i = model.link_index(tip).ok_or_else(|| RobotError::MissingTipLink { path: model.source.clone(), link: tip.into() })?;
        let path = model.path_to(tip_i);
        for (ji, j) in model.joints.iter().enumerate() {
            if matches!(j.kind, JointKind::Revolute { .. }) && !path.contains(&ji) {
                return Err(RobotError::OffChainJoint { path: model.source.clone(), joint: j.name.clone(), tip: tip.into() });
            }
        }
        let mut chain = Vec::with_capacity(path.len());
        let mut actuated = Vec::new();
        let mut limits = Vec::new();
        for &ji in &path {
            let j = &model.joints[ji];
            let act = match j.kind {
                JointKind::Fixed => None,
                JointKind::Revolute { axis, limits: l } => {
                    actuated.push(ji);
                    limits.push(l);
                    Some((actuated.len() - 1, axis))
                }
            };
            chain.push(ChainStep { origin: j.origin, actuated: act });
        }
        Ok(Self { model, tip: tip_i, actuated, chain, limits })
    }

    /// Number of actuated joints n.
    pub fn dof(&self) -> usize {
        self.actuated.len()
    }

    /// Names of the actuated joints, in the order of q.
    pub fn joint_names(&self) -> Vec<&str> {
        self.actuated.iter().map(|&j| self.model.joints[j].name.as_str()).collect()
    }

    /// Limits of the actuated joints, in the order of q.
    pub fn limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// Name of the tip link.
    pub fn tip_name(&self) -> &str {
        &self.model.links[self.tip].name
    }

    /// Checks that `q` has n finite entries.
    pub fn check_configuration(&self, q: &DVector<f64>) -> Result<(), RobotError> {
        if q.len() != self.dof() {
            return Err(RobotError::WrongDof { expected: self.dof(), got: q.len() });
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(RobotError::NonFinite { joint: self.joint_names()[i].into(), value: q[i] });
        }
        Ok(())
    }

    /// Checks `q` as [`Robot::check_configuration`] and against the position limits.
    pub fn check_limits(&self, q: &DVector<f64>) -> Result<(), RobotError> {
        self.check_configuration(q)?;
        for (i, l) in self.limits.iter().enumerate() {
            if !l.contains(q[i]) {
                return Err(RobotError::PositionLimit { joint: self.joint_names()[i].into(), value: q[i], lower: l.lower, upper: l.upper });
            }
        }
        Ok(())
    }

    /// `q` moved into the position limits, entry by entry.
    pub fn clamp_to_limits(&self, q: &DVector<f64>) -> DVector<f64> {
        DVector::from_iterator(q.len(), q.iter().zip(&self.limits).map(|(v, l)| v.clamp(l.lower, l.upper)))
    }

    /// The middle of each joint's range (0 for a continuous joint).
    pub fn mid_configuration(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.dof(),
            self.limits.iter().map(|l| if l.lower.is_finite() && l.upper.is_finite() { 0.5 * (l.lower + l.upper) } else { 0.0 }),
        )
    }

    /// Forward kinematics b_T_tip(q): the tip's pose in the base (root) frame,
    /// the product of each joint's origin and rotation exp(q_i \[axis\]x) along
    /// the chain (URDF semantics). `q` must have n entries (not checked here:
    /// see [`Robot::fk_checked`]).
    pub fn fk(&self, q: &DVector<f64>) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        for s in &self.chain {
            t *= s.origin;
            if let Some((i, axis)) = s.actuated {
                t *= UnitQuaternion::from_axis_angle(&axis, q[i]);
            }
        }
        t
    }

    /// [`Robot::fk`] after [`Robot::check_configuration`].
    pub fn fk_checked(&self, q: &DVector<f64>) -> Result<Isometry3<f64>, RobotError> {
        self.check_configuration(q)?;
        Ok(self.fk(q))
    }

    /// Poses of every link of the model in the base frame, in `model.links`
    /// order, the chain's joints at `q` and any other (fixed) joint as is.
    pub fn link_poses(&self, q: &DVector<f64>) -> Vec<Isometry3<f64>> {
        let m = &self.model;
        let mut poses = vec![Isometry3::identity(); m.links.len()];
        for &l in &m.topological {
            let Some(ji) = m.links[l].parent_joint else { continue };
            let j = &m.joints[ji];
            let mut t = poses[j.parent] * j.origin;
            if let JointKind::Revolute { axis, .. } = j.kind {
                let qi = self.actuated.iter().position(|&a| a == ji).map_or(0.0, |i| q[i]);
                t *= UnitQuaternion::from_axis_angle(&axis, qi);
            }
            poses[l] = t;
        }
        poses
    }

    /// The geometric Jacobian in the base frame, b_J(q) (6 x n): for the tip's
    /// twist [b_v; b_w] = b_J q_dot, b_v the velocity of the tip's origin and
    /// b_w its angular velocity, both expressed in the base frame b. Column i
    /// is [z_i x (p_tip - p_i); z_i] with z_i the axis of joint i and p_i a
    /// point on it, in b (Siciliano et al., "Robotics: Modelling, Planning and
    /// Control", 2009, eq. 3.30).
    pub fn jacobian_base(&self, q: &DVector<f64>) -> (Isometry3<f64>, DMatrix<f64>) {
        let n = self.dof();
        let mut axes: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(n);
        let mut t = Isometry3::identity();
        for s in &self.chain {
            t *= s.origin;
            if let Some((i, axis)) = s.actuated {
                axes.push((t.rotation * axis.into_inner(), t.translation.vector));
                t *= UnitQuaternion::from_axis_angle(&axis, q[i]);
            }
        }
        let p = t.translation.vector;
        let mut j = DMatrix::zeros(6, n);
        for (i, (z, pi)) in axes.iter().enumerate() {
            let v = z.cross(&(p - pi));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(z);
        }
        (t, j)
    }

    /// The geometric Jacobian in the tip frame, c_J(q) (6 x n): the tip's twist
    /// [c_v; c_w] = c_J q_dot expressed in the tip frame itself, c_v the
    /// velocity of the tip's origin, c_w its angular velocity (the "body
    /// Jacobian"). With the camera as tip this is the kinematic screw of the
    /// camera that the interaction matrices take, in their column order
    /// (vx, vy, vz, wx, wy, wz). c_J = diag(b_R_c^T, b_R_c^T) b_J. Returns the
    /// pose b_T_c too.
    pub fn jacobian_tip(&self, q: &DVector<f64>) -> (Isometry3<f64>, DMatrix<f64>) {
        let (t, mut j) = self.jacobian_base(q);
        let rt = t.rotation.inverse();
        for c in 0..j.ncols() {
            let v = rt * Vector3::new(j[(0, c)], j[(1, c)], j[(2, c)]);
            let w = rt * Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
            j.fixed_view_mut::<3, 1>(0, c).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, c).copy_from(&w);
        }
        (t, j)
    }

    /// Pose of the fixed transform from the last actuated joint's frame to
    /// the tip (e.g. flange -> camera): for reports.
    pub fn tip_offset(&self) -> Isometry3<f64> {
        let last = self.chain.iter().rposition(|s| s.actuated.is_some()).map_or(0, |i| i + 1);
        self.chain[last..].iter().fold(Isometry3::identity(), |t, s| t * s.origin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::se3;
    use nalgebra::{Translation3, Vector6};

    fn puma() -> Robot {
        Robot::from_urdf_file(&crate::robot::puma260_urdf_path(), "camera").unwrap()
    }

    #[test]
    fn puma_has_six_joints_and_13_kg() {
        let r = puma();
        assert_eq!(r.dof(), 6);
        assert_eq!(r.joint_names(), ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]);
        let arm = r.model.total_mass_kg() - r.model.links[r.tip].mass_kg;
        assert!((arm - 13.0).abs() < 0.5, "arm mass {arm}");
    }

    /// The URDF is the DH table: compare with A1..A6 built from the table.
    #[test]
    fn fk_matches_the_dh_table() {
        let r = puma();
        let inch = 0.0254;
        let dh = [
            (0.0, std::f64::consts::FRAC_PI_2, 13.0 * inch),
            (8.0 * inch, 0.0, -2.5 * inch),
            (0.0, -std::f64::consts::FRAC_PI_2, -2.5 * inch),
            (0.0, std::f64::consts::FRAC_PI_2, 8.0 * inch),
            (0.0, -std::f64::consts::FRAC_PI_2, 0.0),
            (0.0, 0.0, 2.5 * inch),
        ];
        let q = DVector::from_vec(vec![0.3, -0.7, 0.4, 1.1, 0.9, -0.5]);
        let mut t = Isometry3::identity();
        for (i, &(a, alpha, d)) in dh.iter().enumerate() {
            t = t
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[i])
                * Translation3::new(a, 0.0, d)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha);
        }
        let e = r.model.link_index("flange").unwrap();
        let (dp, dr) = se3::pose_distance(&t, &r.link_poses(&q)[e]);
        assert!(dp < 1e-12 && dr < 1e-8, "{dp} {dr}");
        // The camera: 105 mm along the tool axis.
        let c = r.fk(&q);
        let expect = t * Translation3::new(0.0, 0.0, 0.105);
        assert!(se3::pose_distance(&c, &expect).0 < 1e-12);
    }

    #[test]
    fn tip_jacobian_matches_finite_differences() {
        let r = puma();
        let q = DVector::from_vec(vec![0.2, 0.5, -0.9, 0.3, 1.2, -0.4]);
        let (t0, j) = r.jacobian_tip(&q);
        let h = 1e-6;
        for i in 0..6 {
            let mut qp = q.clone();
            qp[i] += h;
            let mut qm = q.clone();
            qm[i] -= h;
            let xi: Vector6<f64> = (se3::log(&(t0.inverse() * r.fk(&qp))) - se3::log(&(t0.inverse() * r.fk(&qm)))) / (2.0 * h);
            for k in 0..6 {
                assert!((xi[k] - j[(k, i)]).abs() < 1e-9, "J[{k},{i}] {} vs fd {}", j[(k, i)], xi[k]);
            }
        }
    }
}
