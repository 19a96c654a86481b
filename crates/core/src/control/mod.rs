//! Control: the feature sets (the paper's, and Tahri-Chaumette 2005's), their
//! stacked interaction matrices, the IBVS law with saturation, and the rules
//! that end a run. Depends on `moments`, never the other way.

pub mod features;
pub mod law;
pub mod tahri;

pub use features::{euler_zyx, interaction_tilt_rows, paper_features, paper_interaction, plane_from_tilt};
pub use law::{ControlError, Law, condition_number};
