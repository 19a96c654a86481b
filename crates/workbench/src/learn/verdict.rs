//! Whether an outline can be learned, said before any training: from its
//! shape ([`of_shape`]) and from how far apart the recipe's inputs keep the
//! grid's views ([`of_grid`]).
//!
//! Two things make a network fail on an outline, whatever its training:
//!
//! - **alpha is undefined.** The estimator reads the roll from the image
//!   orientation alpha = 1/2 atan2(2 mu11, mu20 - mu02) (Chaumette 2004,
//!   eq. 25), and its inputs are taken in the principal frame. A disc, a
//!   square, a regular polygon, any outline with 3-fold or higher rotational
//!   symmetry has mu20 = mu02 and mu11 = 0: no principal axes. Nearly
//!   isotropic second moments make alpha turn with every small tilt, and a
//!   tilt of t foreshortens one axis by cos^2 t, so an outline less elongated
//!   than 1/cos^2(40 deg) = 1.7 has views in the paper's grid where the image
//!   is isotropic.
//! - **the inputs coincide.** Views whose inputs are equal cannot be told
//!   apart by any network ([`crate::separability`]): the worst confusion,
//!   the closest pair of views at least 5 degrees apart, in the inputs'
//!   normalized units.

use super::ShapeFacts;
use crate::separability::Separability;
use std::fmt;

/// Below this eccentricity (elongation 1.22) alpha turns too fast with the
/// tilt for a network to follow it: an outline is refused (a triangle
/// stretched to elongation 1.1 gave errors of 16 degrees RMS).
pub const REFUSE_ECCENTRICITY: f64 = 0.1;
/// Below this eccentricity (elongation 1.7 = 1/cos^2(40 deg)) the paper's
/// grid has views whose image is isotropic: marginal.
pub const MARGINAL_ECCENTRICITY: f64 = 0.26;
/// Below this third-order asymmetry (and above central symmetry) the
/// outline's own odd moments are of the size of the perspective's: the
/// readings of (beta, gamma) and (-beta, -gamma) nearly tie. Marginal.
pub const MARGINAL_ASYMMETRY: f64 = 0.05;
/// Below this worst-confusion distance (normalized input units) the inputs
/// do not tell views 5 degrees apart: refused.
pub const REFUSE_CONFUSION: f64 = 2e-3;
/// Below this one, marginal.
pub const MARGINAL_CONFUSION: f64 = 5e-3;
/// The accuracy `learn` aims at: RMS on the half-step grid, degrees. A
/// network past it is written with a warning ([`of_errors`]).
pub const GOAL_RMS_DEG: f64 = 0.3;
/// Past this RMS on the half-step grid (degrees) a network is not written.
pub const REFUSE_RMS_DEG: f64 = 1.0;

/// How an outline is judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Learned as it is.
    Accept,
    /// Learned, with a warning: the network's error may be large.
    Marginal,
    /// Not learned: no network reads it.
    Refuse,
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Level::Accept => "accepted",
            Level::Marginal => "marginal",
            Level::Refuse => "refused",
        })
    }
}

/// The verdict: the level, the reasons for it and, where it is not
/// [`Level::Accept`], the methods that still servo on the outline.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub level: Level,
    pub reasons: Vec<String>,
    pub methods: Vec<String>,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.level)?;
        if !self.reasons.is_empty() {
            write!(f, ": {}", self.reasons.join("; "))?;
        }
        if !self.methods.is_empty() {
            write!(f, ". {}", self.methods.join("; "))?;
        }
        Ok(())
    }
}

impl Verdict {
    fn raise(&mut self, level: Level, reason: String) {
        self.level = self.level.max(level);
        self.reasons.push(reason);
    }

    fn advise(&mut self, m: &str) {
        if !self.methods.iter().any(|x| x == m) {
            self.methods.push(m.to_string());
        }
    }
}

const NO_ALPHA_METHODS: &str = "every method here (nn and its variants, tahri2005 and its variants) reads the roll about the optical axis from alpha, so none servos on this outline as it is: add a mark that breaks its symmetry, or use an elongated outline (principal second moments at least 20 % apart)";
const TILT_METHODS: &str =
    "tahri2005 and tahri2005-desired (the Tahri-Chaumette 2005 features: invariants, no network) still servo on it where alpha is defined";

/// The verdict on the outline's shape alone.
pub fn of_shape(s: &ShapeFacts, other_regions: usize) -> Verdict {
    let mut v = Verdict { level: Level::Accept, reasons: Vec::new(), methods: Vec::new() };
    let e = s.eccentricity;
    if e < 1e-6 {
        v.raise(
            Level::Refuse,
            format!(
                "its second moments are isotropic (eccentricity {e:.1e}), as a disc's, a square's, a regular polygon's or any outline's with 3-fold or higher rotational symmetry: its orientation alpha is undefined"
            ),
        );
        v.advise(NO_ALPHA_METHODS);
    } else if e < REFUSE_ECCENTRICITY {
        v.raise(
            Level::Refuse,
            format!(
                "its second moments are nearly isotropic (elongation {:.3}, eccentricity {e:.3} < {REFUSE_ECCENTRICITY}): its orientation alpha turns with every small tilt, and is undefined at many of the grid's views",
                s.elongation
            ),
        );
        v.advise(NO_ALPHA_METHODS);
    } else if e < MARGINAL_ECCENTRICITY {
        v.raise(
            Level::Marginal,
            format!(
                "its second moments are close to isotropic (elongation {:.3} < 1.7, eccentricity {e:.3} < {MARGINAL_ECCENTRICITY}): some tilts of the grid see an isotropic image, alpha turns fast with the tilt, and the roll read from it is sensitive to image noise",
                s.elongation
            ),
        );
    }
    if !s.centrally_symmetric && s.asymmetry < MARGINAL_ASYMMETRY {
        v.raise(
            Level::Marginal,
            format!(
                "it is nearly centrally symmetric (third-order asymmetry {:.1e} < {MARGINAL_ASYMMETRY}): its own odd moments are of the size of the perspective's, so the views at (beta, gamma) and (-beta, -gamma) look almost alike; making it symmetric, or its asymmetry plainer, helps",
                s.asymmetry
            ),
        );
    }
    if other_regions > 0 {
        v.raise(Level::Marginal, format!("the mask has {other_regions} more white region(s), left out: only the largest is the target"));
    }
    v
}

/// The verdict of the grid: the shape's, joined by the separability of the
/// recipe's inputs over the `total` views at Z_d, of which `undefined` have
/// an undefined input (alpha).
pub fn of_grid(shape: &Verdict, s: &Separability, undefined: usize, total: usize, symmetric: bool) -> Verdict {
    let mut v = shape.clone();
    let d = s.confusion_distance;
    let ((b1, g1), (b2, g2)) = s.confusion_pair;
    if !(d >= REFUSE_CONFUSION) {
        v.raise(
            Level::Refuse,
            format!(
                "its moments cannot tell the tilt apart: the views ({b1}, {g1}) and ({b2}, {g2}) deg, {:.0} deg or more apart, have inputs {d:.1e} apart in normalized units (< {REFUSE_CONFUSION:.0e})",
                s.min_apart_deg
            ),
        );
        v.advise(TILT_METHODS);
    } else if d < MARGINAL_CONFUSION {
        v.raise(
            Level::Marginal,
            format!(
                "its moments barely tell the tilt apart: the views ({b1}, {g1}) and ({b2}, {g2}) deg have inputs only {d:.1e} apart in normalized units (< {MARGINAL_CONFUSION:.0e}), so image noise of that size confuses them"
            ),
        );
        v.advise(TILT_METHODS);
    }
    if !symmetric && !(s.sign_gap_min >= REFUSE_CONFUSION) {
        v.raise(
            Level::Marginal,
            format!(
                "the inputs at ({}, {}) deg and at the opposite tilt are only {:.1e} apart",
                s.sign_gap_min_at.0, s.sign_gap_min_at.1, s.sign_gap_min
            ),
        );
    }
    if undefined * 100 > total {
        v.raise(
            Level::Marginal,
            format!("alpha is undefined at {undefined} of the {total} grid views at Z_d (an isotropic image), left out of the training"),
        );
    }
    v
}

/// The check after training, on the half-step grid's RMS errors (degrees):
/// past [`REFUSE_RMS_DEG`] refused, past [`GOAL_RMS_DEG`] marginal; `None`
/// within the goal. The last guard against a silent bad network.
pub fn of_errors(rms_beta_deg: f64, rms_gamma_deg: f64) -> Option<(Level, String)> {
    let worst = rms_beta_deg.max(rms_gamma_deg);
    let text = |limit: f64| {
        format!(
            "the trained network's RMS error on the half-step grid is {rms_beta_deg:.3} / {rms_gamma_deg:.3} deg (beta / gamma), above {limit} deg"
        )
    };
    if !(worst <= REFUSE_RMS_DEG) {
        Some((Level::Refuse, text(REFUSE_RMS_DEG)))
    } else if worst > GOAL_RMS_DEG {
        Some((Level::Marginal, text(GOAL_RMS_DEG)))
    } else {
        None
    }
}
