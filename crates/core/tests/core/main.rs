//! The core crate's integration tests, one binary (it links no renderer or
//! physics engine): finite differences of the interaction rows, invariance of
//! the invariants, image moments against polygon moments, ViSP's golden
//! cases, and the tilt estimator.

#[path = "../common/mod.rs"]
mod common;

mod control_fd;
mod estimator;
mod image_convergence;
mod interaction_fd;
mod invariance;
mod sweep_golden;
mod visp_golden;
