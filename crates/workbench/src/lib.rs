//! moment-servo-workbench: what a researcher runs around the method. [`scene`]
//! reads a task file (target, camera, robot base, poses, gains) and solves
//! its joint configurations; [`sweep`] runs many starts and scores them;
//! [`grid`], [`train`], [`fit`] and [`eval`] regenerate the tilt network's
//! training grid, train the network, wrap it in a network file and evaluate
//! it; [`separability`] measures whether a grid's inputs determine the
//! tilt; [`learn`] goes from an outline to a network in one call, choosing
//! the recipe and refusing outlines that cannot be learned; [`inspect`] reports what the
//! controller sees of a region; [`resolve`] names and assembles a run's
//! parts (a built-in name or a file, its network, its camera); [`shipped`]
//! holds the data files compiled in.

pub mod eval;
pub mod fit;
pub mod grid;
pub mod inspect;
pub mod learn;
pub mod resolve;
pub mod robots;
pub mod scene;
pub mod separability;
pub mod shipped;
pub mod sweep;
pub mod train;

pub use grid::{Grid, GridError, GridSpec};
