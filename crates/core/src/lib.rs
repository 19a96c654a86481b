//! moment-servo-core: the method of image-moment visual servoing of planar
//! objects and the loop that runs it, with no frame pipeline, file format
//! beyond the network's, renderer, physics engine or command line.
//!
//! The modules follow the loop, each knowing nothing of those after it:
//! [`camera`] (intrinsics) and [`target`] (planar outlines) make an image;
//! [`source`] turns a camera pose into moments ([`source::MomentSource`],
//! with the exact analytic camera); [`moments`] holds the moments, the
//! Tahri-Chaumette invariants and their interaction matrices, [`plane`] the
//! object plane 1/Z = A x + B y + C; [`estimator`] reads the tilt from the
//! moments (the paper's network); [`control`] builds the features and the
//! law; [`robot`] the arm's kinematics and IK; [`servo`] closes the loop over
//! a [`servo::Plant`], and [`servo::method`] holds the methods as data.
//! Frames are the vision crate's, scenes, sweeps and training the
//! workbench's.

pub mod camera;
pub mod control;
pub mod estimator;
pub mod moments;
pub mod plane;
pub mod polyfile;
pub mod rng;
pub mod robot;
pub mod servo;
pub mod source;
pub mod target;

/// The project's data folder (robots/, scenes/), at the workspace root.
pub fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")).to_path_buf()
}

/// A closed set of named values (the methods, the renderers): the names the
/// command line and the files use, each with a line of help.
pub trait Named: Sized + Copy + PartialEq + 'static {
    /// Every value, in the order help lists them.
    const ALL: &'static [Self];

    /// The name on the command line and in files.
    fn name(self) -> &'static str;

    /// One line for `--help`.
    fn help(self) -> &'static str;

    /// The value named `name`.
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == name)
    }
}
