//! Control: the feature sets (the paper's, and Tahri-Chaumette 2005's), their
//! stacked interaction matrices, the IBVS law with saturation, and the rules
//! that end a run. Depends on `moments`, never the other way.

pub mod features;
pub mod law;
pub mod tahri;

pub use features::{interaction_tilt_rows, paper_features, paper_interaction};
pub use law::{Conditioning, ControlError, Inverse, Law, condition_number, scaled_condition_number, truncated_pseudo_inverse};

/// The slots of the six-feature vectors s, s* and e = s - s*, in the paper's
/// order [x_g, y_g, a, m_x, m_y, alpha]. The Tahri-Chaumette baseline puts
/// x_n, y_n, a_n, its two invariants and alpha in the same slots.
pub mod slot {
    pub const X_G: usize = 0;
    pub const Y_G: usize = 1;
    pub const AREA: usize = 2;
    pub const M_X: usize = 3;
    pub const M_Y: usize = 4;
    pub const ALPHA: usize = 5;
}
