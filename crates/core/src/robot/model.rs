//! The robot read from a URDF (urdf-rs), validated, as a tree of f64 frames
//! and the serial chain from the root link to the camera link.

use super::RobotError;
use nalgebra::{Isometry3, Unit, Vector3};
use std::collections::HashMap;
use std::path::Path;

use super::se3::pose_from_xyz_rpy;

/// Position, velocity and effort limits of one joint (URDF `<limit>`), SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position, rad (`-inf` for a continuous joint).
    pub lower: f64,
    /// Highest position, rad (`+inf` for a continuous joint).
    pub upper: f64,
    /// Largest speed, rad/s (> 0).
    pub velocity: f64,
    /// Largest torque, N m (> 0).
    pub effort: f64,
}

impl JointLimits {
    /// `q` lies in [lower, upper].
    pub fn contains(&self, q: f64) -> bool {
        q >= self.lower && q <= self.upper
    }
}

/// What a joint allows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    /// No motion.
    Fixed,
    /// Rotation by q about `axis` (a unit vector in the joint frame), with limits.
    Revolute { axis: Unit<Vector3<f64>>, limits: JointLimits },
}

/// One URDF joint: the child link's frame is `parent * origin * motion(q)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    pub parent: usize,
    pub child: usize,
    /// Pose of the joint frame in the parent link's frame (URDF `<origin>`).
    pub origin: Isometry3<f64>,
    pub kind: JointKind,
}

/// One URDF link.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub name: String,
    /// The joint whose child this link is; `None` for the root.
    pub parent_joint: Option<usize>,
    /// Mass from `<inertial>`, kg (0 where none is given).
    pub mass_kg: f64,
}

/// A validated kinematic tree: one root, every link reached by exactly one
/// joint, every value finite, every movable joint with sane limits.
#[derive(Debug, Clone)]
pub struct RobotModel {
    pub name: String,
    /// Where the model was read from (for messages).
    pub source: String,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
    /// Links ordered so that every parent comes before its children.
    pub topological: Vec<usize>,
}

/// Joint types this crate simulates.
fn joint_kind_name(t: &urdf_rs::JointType) -> &'static str {
    match t {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

impl RobotModel {
    /// Reads and validates a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self, RobotError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io { path: shown.clone(), source })?;
        Self::from_urdf_str(&text, &shown)
    }

    /// Parses and validates URDF text; `source` names it in errors.
    pub fn from_urdf_str(text: &str, source: &str) -> Result<Self, RobotError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| RobotError::Malformed { path: source.into(), message: e.to_string() })?;
        Self::from_urdf(&robot, source)
    }

    /// Validates an already parsed URDF.
    pub fn from_urdf(robot: &urdf_rs::Robot, source: &str) -> Result<Self, RobotError> {
        let path = source.to_string();
        if robot.links.is_empty() {
            return Err(RobotError::NoLinks { path });
        }
        let mut by_name: HashMap<&str, usize> = HashMap::new();
        let mut links = Vec::with_capacity(robot.links.len());
        for (i, l) in robot.links.iter().enumerate() {
            if by_name.insert(l.name.as_str(), i).is_some() {
                return Err(RobotError::Duplicate { path, kind: "link", name: l.name.clone() });
            }
            let m = l.inertial.mass.value;
            if !(m.is_finite() && m >= 0.0) {
                return Err(RobotError::BadValue {
                    path,
                    element: format!("link `{}`", l.name),
                    field: "inertial.mass",
                    value: m,
                    expected: "finite and >= 0",
                });
            }
            let ine = &l.inertial.inertia;
            for (field, v) in [
                ("inertial.inertia.ixx", ine.ixx),
                ("inertial.inertia.ixy", ine.ixy),
                ("inertial.inertia.ixz", ine.ixz),
                ("inertial.inertia.iyy", ine.iyy),
                ("inertial.inertia.iyz", ine.iyz),
                ("inertial.inertia.izz", ine.izz),
            ] {
                if !v.is_finite() {
                    return Err(RobotError::BadValue { path, element: format!("link `{}`", l.name), field, value: v, expected: "finite" });
                }
            }
            links.push(Link { name: l.name.clone(), parent_joint: None, mass_kg: m });
        }

        let mut joint_names: HashMap<&str, usize> = HashMap::new();
        let mut joints = Vec::with_capacity(robot.joints.len());
        for (ji, j) in robot.joints.iter().enumerate() {
            if joint_names.insert(j.name.as_str(), ji).is_some() {
                return Err(RobotError::Duplicate { path, kind: "joint", name: j.name.clone() });
            }
            let find = |field: &'static str, link: &str| {
                by_name.get(link).copied().ok_or_else(|| RobotError::MissingLink {
                    path: path.clone(),
                    joint: j.name.clone(),
                    field,
                    link: link.to_string(),
                })
            };
            let parent = find("parent", &j.parent.link)?;
            let child = find("child", &j.child.link)?;
            let element = format!("joint `{}`", j.name);
            let bad = |field: &'static str, value: f64, expected: &'static str| RobotError::BadValue {
                path: path.clone(),
                element: element.clone(),
                field,
                value,
                expected,
            };
            for (field, v) in [
                ("origin.xyz[0]", j.origin.xyz[0]),
                ("origin.xyz[1]", j.origin.xyz[1]),
                ("origin.xyz[2]", j.origin.xyz[2]),
                ("origin.rpy[0]", j.origin.rpy[0]),
                ("origin.rpy[1]", j.origin.rpy[1]),
                ("origin.rpy[2]", j.origin.rpy[2]),
            ] {
                if !v.is_finite() {
                    return Err(bad(field, v, "finite"));
                }
            }
            if parent == child {
                return Err(RobotError::Loop { path, joint: j.name.clone(), link: j.child.link.clone() });
            }
            let origin = pose_from_xyz_rpy(*j.origin.xyz, *j.origin.rpy);
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let a = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
                    for (field, v) in [("axis.xyz[0]", a.x), ("axis.xyz[1]", a.y), ("axis.xyz[2]", a.z)] {
                        if !v.is_finite() {
                            return Err(bad(field, v, "finite"));
                        }
                    }
                    if a.norm() < 1e-9 {
                        return Err(bad("axis.xyz", a.norm(), "a non-zero vector"));
                    }
                    let l = &j.limit;
                    let continuous = matches!(j.joint_type, urdf_rs::JointType::Continuous);
                    if !continuous {
                        if !l.lower.is_finite() {
                            return Err(bad("limit.lower", l.lower, "finite"));
                        }
                        if !l.upper.is_finite() {
                            return Err(bad("limit.upper", l.upper, "finite"));
                        }
                        if !(l.lower < l.upper) {
                            return Err(bad("limit.upper", l.upper, "greater than limit.lower"));
                        }
                    }
                    if !(l.velocity.is_finite() && l.velocity > 0.0) {
                        return Err(bad("limit.velocity", l.velocity, "finite and > 0"));
                    }
                    if !(l.effort.is_finite() && l.effort > 0.0) {
                        return Err(bad("limit.effort", l.effort, "finite and > 0"));
                    }
                    let (lower, upper) = if continuous { (f64::NEG_INFINITY, f64::INFINITY) } else { (l.lower, l.upper) };
                    JointKind::Revolute {
                        axis: Unit::new_normalize(a),
                        limits: JointLimits { lower, upper, velocity: l.velocity, effort: l.effort },
                    }
                }
                ref other => {
                    return Err(RobotError::UnsupportedJoint { path, joint: j.name.clone(), joint_type: joint_kind_name(other) });
                }
            };
            if let Some(prev) = links[child].parent_joint {
                return Err(RobotError::Loop {
                    path,
                    joint: j.name.clone(),
                    link: format!("{} (already the child of joint `{}`)", links[child].name, robot.joints[prev].name),
                });
            }
            links[child].parent_joint = Some(ji);
            joints.push(Joint { name: j.name.clone(), parent, child, origin, kind });
        }

        let roots: Vec<usize> = (0..links.len()).filter(|&i| links[i].parent_joint.is_none()).collect();
        if roots.is_empty() {
            // Every link has a parent: the joints close a loop.
            let j = &joints[0];
            return Err(RobotError::Loop { path, joint: j.name.clone(), link: links[j.child].name.clone() });
        }
        if roots.len() > 1 {
            return Err(RobotError::Disconnected { path, links: roots.iter().map(|&i| links[i].name.clone()).collect() });
        }
        let root = roots[0];

        // Walk from the root; a link not reached sits on a loop.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for (ji, j) in joints.iter().enumerate() {
            children[j.parent].push(ji);
        }
        let mut topological = Vec::with_capacity(links.len());
        let mut stack = vec![root];
        let mut seen = vec![false; links.len()];
        while let Some(l) = stack.pop() {
            if seen[l] {
                continue;
            }
            seen[l] = true;
            topological.push(l);
            for &ji in children[l].iter().rev() {
                stack.push(joints[ji].child);
            }
        }
        if let Some(l) = (0..links.len()).find(|&l| !seen[l]) {
            let ji = links[l].parent_joint.unwrap_or(0);
            return Err(RobotError::Loop { path, joint: joints[ji].name.clone(), link: links[l].name.clone() });
        }

        Ok(Self { name: robot.name.clone(), source: source.into(), links, joints, root, topological })
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Total mass of all links, kg.
    pub fn total_mass_kg(&self) -> f64 {
        self.links.iter().map(|l| l.mass_kg).sum()
    }

    /// The joints from the root to `link`, root first.
    pub fn path_to(&self, link: usize) -> Vec<usize> {
        let mut path = Vec::new();
        let mut l = link;
        while let Some(j) = self.links[l].parent_joint {
            path.push(j);
            l = self.joints[j].parent;
        }
        path.reverse();
        path
    }
}
