//! Image moments of planar objects: raw and central moments, the orientation
//! alpha, the Tahri-Chaumette invariants, and their interaction matrices.
//!
//! Pure f64 math, no I/O. Coordinates are normalized image coordinates
//! (x = (u - u0)/px, y = (v - v0)/py), as in ViSP. The dependencies between the
//! quantities are types, so the compute order is fixed by the compiler:
//!
//! ```text
//! polygon --> Moments (m_ij) --> CentralMoments (mu_ij, x_g, y_g, a)
//!                                            |--> alpha
//!                                            '--> Invariants (I_1..I_15, c_1..c_10)
//! interaction::*  L of m_ij, mu_ij, x_g, y_g, a, alpha, c_k for a Plane
//! ```
//!
//! References: \[2\] F. Chaumette, "Image moments: a general and useful set of
//! features for visual servoing", IEEE T-RO 20(4), 2004. \[5\] O. Tahri,
//! F. Chaumette, "Point-based and region-based image moments for visual
//! servoing of planar objects", IEEE T-RO 21(6), 2005.

mod alpha;
mod central;
pub mod dual;
pub mod interaction;
mod invariants;
mod raw;

pub use alpha::{ALPHA_MIN_ECCENTRICITY, Alpha, FullTurnReference};
pub use central::CentralMoments;
pub use invariants::{Invariants, symmetric_invariants, symmetric_invariants_of};
pub use raw::Moments;
pub(crate) use raw::binomials;

use thiserror::Error;

/// What can go wrong when computing moments from user data.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MomentError {
    /// A polygon needs at least three vertices.
    #[error("a polygon needs at least 3 vertices, got {got}")]
    TooFewVertices { got: usize },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {index} is not finite: ({x}, {y})")]
    NonFiniteVertex { index: usize, x: f64, y: f64 },
    /// The region has (numerically) zero area: nothing to take moments of.
    #[error("the region has zero area (m00 = {m00:e})")]
    ZeroArea { m00: f64 },
    /// No pixel of the image belongs to the object.
    #[error("the image holds no object pixel (empty mask)")]
    EmptyImage,
    /// The pixel buffer does not match the stated size.
    #[error("image buffer of {len} bytes is too small for {width} x {height} with stride {stride}")]
    BadImageBuffer { width: usize, height: usize, stride: usize, len: usize },
    /// The image's pixels are not 8-bit (the moments of an image read Mono8).
    #[error("the moments of an image read 8-bit pixels, not {container}-bit ones")]
    ImageDepth { container: u8 },
    /// A computation needs moments of a higher order than were computed.
    #[error("moments of order {needed} are needed, only order {have} was computed")]
    OrderTooLow { needed: usize, have: usize },
}

/// Number of moments m_ij with i + j <= order: (order + 1)(order + 2) / 2.
pub const fn triangle_len(order: usize) -> usize {
    (order + 1) * (order + 2) / 2
}

/// Flat index of (i, j) in the triangular storage, grouped by total order
/// n = i + j, then by j: index = n(n + 1)/2 + j.
#[inline]
pub const fn triangle_index(i: usize, j: usize) -> usize {
    let n = i + j;
    n * (n + 1) / 2 + j
}
