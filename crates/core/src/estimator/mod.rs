//! The tilt estimator: beta, gamma (the camera's rotation about the x and y
//! axes of the desired frame, [`pose`]) from the image's moments by a small
//! MLP (the paper's Section 3): its inputs ([`features`]), network
//! ([`mlp`]), file format ([`netfile`]) and the record of its training
//! ([`spec`]); and an analytic twin that returns the true angles, so runs
//! and tests can compare the two. The training grid, the training and the
//! evaluation are the workbench's (`moment_servo_workbench::{grid, train,
//! eval}`).
//!
//! ```text
//! MomentSource --grid--> Grid CSV --train (LM)--> NetFile JSON --NnTilt--> Tilt
//!                                                  TrueTilt (c_T_o) -----> Tilt
//! ```

pub mod depth;
pub mod features;

pub mod mlp;
pub mod netfile;
pub mod nn;
pub mod pose;
pub mod recentre;
pub mod reference;
pub mod spec;

pub use features::{Feature, FeatureError};
pub use mlp::{Mlp, MlpError};
pub use netfile::{NetError, NetFile};
pub use nn::{NnTilt, NnTiltError};
pub use pose::Tilt;
pub use spec::{GridSpec, SpecError, TrainConfig, TrainReport};

use crate::moments::CentralMoments;
use nalgebra::Isometry3;
use thiserror::Error;

/// What an estimator is given about one image: its central moments (order
/// >= 5 for the c inputs) and, in simulation, the true pose of the target.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub mu: &'a CentralMoments,
    /// c_T_o, when the truth is known (simulation); `None` on hardware.
    pub c_t_o: Option<&'a Isometry3<f64>>,
}

/// Why an estimate failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EstimateError {
    #[error(transparent)]
    Feature(#[from] FeatureError),
    #[error("the true-tilt estimator needs the true pose, and this view has none")]
    NoTruth,
    #[error(transparent)]
    Moments(#[from] crate::moments::MomentError),
    #[error(transparent)]
    Alpha(#[from] crate::moments::Alpha),
    #[error("the reference view of the network's reading: {0}")]
    Reference(String),
}

/// beta, gamma from one view (the estimator behind a trait with an
/// analytic twin).
pub trait TiltEstimator: Send + Sync {
    /// A short name for reports (`nn:c1,c2,c3,c4`, `true`).
    fn name(&self) -> String;
    /// The order of the central moments [`View::mu`] must have.
    fn moment_order(&self) -> usize {
        5
    }
    fn estimate(&self, view: &View<'_>) -> Result<Tilt, EstimateError>;
}

/// The analytic twin: the true (beta, gamma) of the view's pose
/// ([`pose::tilt_of_pose`]: cd_R_c = c_R_o^T = Rz(alpha) Ry(gamma) Rx(beta)).
#[derive(Debug, Clone, Copy, Default)]
pub struct TrueTilt;

impl TiltEstimator for TrueTilt {
    fn name(&self) -> String {
        "true".into()
    }
    fn estimate(&self, view: &View<'_>) -> Result<Tilt, EstimateError> {
        let pose = view.c_t_o.ok_or(EstimateError::NoTruth)?;
        Ok(pose::tilt_of_pose(pose).0)
    }
}
