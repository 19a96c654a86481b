//! The network estimator: (beta, gamma) of any view, rolled and off-centre,
//! from a network trained on the grid's views (no roll, centred at Z_d).
//!
//! A network trained as the paper's, on views with no roll, reads an image only
//! up to its rotation: its inputs are rotation invariant (c_k) or taken in the
//! principal-axis frame (pa, pd). What it returns is the part T = Ry(gamma')
//! Rx(beta') of cd_R_v = T Rz(theta) (every rotation has this form,
//! [`super::pose::yx_part`]), v the camera the inputs were read in: the real one, or
//! the virtual one that sees the view re-centred ([`recentre`]). The roll
//! theta follows from the image orientation, and the tilt from the whole
//! rotation:
//!
//! 1. c_R_v = I, or the re-centring rotation; mu_v the moments seen by v.
//! 2. x = the inputs of mu_v, in its principal frame alpha_v in (-pi/2, pi/2].
//! 3. T = net(x). The reference: the grid's own view whose label is T (a
//!    grid pose, re-centred as the grid was), with rotation
//!    cd_R_ref = T_ref Rz(theta_ref) and image orientation alpha_ref.
//!    phi = theta_ref + alpha_ref and the reference's inputs depend on T
//!    alone: the network file tabulates them ([`super::reference`]), and
//!    they are computed exactly only where its table does not reach.
//! 4. The view is the reference turned about the optical axis by
//!    theta - theta_ref, which turns the image by theta_ref - theta:
//!    theta = theta_ref + alpha_ref - alpha_v.
//! 5. cd_R_c = T Rz(theta) c_R_v^T; (beta, gamma) are its ZYX angles
//!    ([`super::pose::euler_of`], the paper's Section 2.3 order).
//!
//! The principal frame is fixed only modulo a half turn. A view whose roll
//! carries its principal axis across +-90 degrees, relative to the grid view
//! it resembles, is that view turned by pi, and its odd-order pa, pd inputs
//! are negated. So both readings are made, of x and of x with the odd inputs
//! negated (alpha_v + pi), and the one whose reference inputs lie nearer to
//! the inputs read (in the network's normalized units; `sa` left out, as the
//! reference is at Z_d and the view need not be) is kept. For a centrally
//! symmetric target the two tie and agree: Rz(pi) T Rz(theta) = (-T)
//! Rz(theta + pi) is the same image by the target's symmetry, and a left
//! factor Rz(pi) leaves the ZYX (beta, gamma) unchanged. A reading outside
//! the network's range (the grid's, plus [`RANGE_MARGIN_DEG`]) is an
//! extrapolation, not the label of any grid view: it is dropped when the
//! other reading lies within the range (for an asymmetric target the wrong
//! reading is often far out).
//!
//! **Deviation from the paper**, which feeds the network's output to m_x, m_y
//! directly: that is right only with no roll, and the paper's tasks start
//! rolled by 37 to 81 degrees (Euler alpha of cd_R_c), where the direct
//! reading is off by tens of degrees (Task 3: truth (-30, 36), direct (-1.0,
//! 47.1)).

use super::features::{self, Context, Feature};
use super::pose::{Tilt, euler_of, grid_pose, yx_part};
use super::recentre;
use super::reference::{ReferenceTable, TableError};
use super::{EstimateError, NetFile, TiltEstimator, View};
use crate::moments::CentralMoments;
use crate::source::{ExactCamera, MomentSource};
use crate::target::{Target, TargetError};
use nalgebra::{Rotation3, Vector3};
use std::f64::consts::PI;

/// How far beyond the grid's range a reading is still taken for one, degrees
/// (the network's own error at the range's edge is a fraction of a degree).
pub const RANGE_MARGIN_DEG: f64 = 2.0;

/// Why a network estimator cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum NnTiltError {
    #[error("the network's target `{name}`: {source}")]
    Target { name: String, source: TargetError },
    #[error("the network was trained for target `{net}`, not `{given}`")]
    WrongTarget { net: String, given: String },
    #[error("the network file's reference table: {0}")]
    Table(String),
}

/// The network estimator (module doc).
#[derive(Debug, Clone)]
pub struct NnTilt {
    pub net: NetFile,
    /// The grid's target: the reference views are its exact projections.
    target: Target,
}

/// A reading of one view: the tilt, the roll of cd_R_v, and how far the
/// reference's inputs are from the inputs read.
#[derive(Debug, Clone, Copy)]
struct Reading {
    t: Tilt,
    theta: f64,
    residual: f64,
}

impl NnTilt {
    /// For the outline the network file carries, else the target named in
    /// the network's grid (`star`, `whale`, or a polygon file's path).
    pub fn new(net: NetFile) -> Result<Self, NnTiltError> {
        let name = net.provenance.grid.target.clone();
        let target = match &net.outline {
            Some(v) => Target::from_polygon(&name, v.iter().map(|&[x, y]| nalgebra::Point2::new(x, y)).collect()),
            None => Target::by_name(&name),
        }
        .map_err(|source| NnTiltError::Target { name, source })?;
        Self::checked(net, target)
    }

    /// For a target given (its name must be the grid's).
    pub fn with_target(net: NetFile, target: Target) -> Result<Self, NnTiltError> {
        if net.provenance.grid.target != target.name {
            return Err(NnTiltError::WrongTarget { net: net.provenance.grid.target.clone(), given: target.name.clone() });
        }
        Self::checked(net, target)
    }

    /// The estimator, once its file's table has passed [`Self::check_table`].
    fn checked(net: NetFile, target: Target) -> Result<Self, NnTiltError> {
        let nn = Self { net, target };
        nn.check_table()?;
        Ok(nn)
    }

    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The features' context: the desired area in normalized units.
    pub fn context(&self) -> Context {
        let cam = &self.net.provenance.grid.camera;
        Context { desired_area: self.net.provenance.desired_area_px / (cam.px * cam.py) }
    }

    /// The network's output for the inputs x (degrees in the file, radians here).
    pub fn from_inputs(&self, x: &[f64]) -> Tilt {
        let y = self.net.network.eval(x);
        Tilt::from_deg(y[0], y[1])
    }

    fn recentred(&self) -> bool {
        self.net.provenance.grid.recentred
    }

    /// Order of the inputs' moments.
    fn input_order(&self) -> usize {
        self.net.inputs.iter().map(Feature::order).max().unwrap_or(2).max(2)
    }

    /// The view as the network's grid saw its views: the virtual rotation
    /// c_R_v and the moments seen by v.
    fn as_grid_sees(&self, mu: &CentralMoments) -> Result<(Rotation3<f64>, CentralMoments), EstimateError> {
        if !self.recentred() {
            return Ok((Rotation3::identity(), mu.clone()));
        }
        Ok(recentre::recentre(mu, self.input_order())?)
    }

    /// Step 3, exactly: the values a [`ReferenceTable`] holds at T, phi =
    /// theta_ref + alpha_ref (the reference view's roll and image
    /// orientation), then its inputs x_ref. On a re-centred grid the label of
    /// the grid pose P is yx_part(cd_R_P c_R_v(P)), a little off P: P is
    /// found by the fixed point P <- P + (T - label(P)) from P = T (the label
    /// moves with P at a rate near 1; three steps leave 1e-10 rad).
    pub fn exact_reference_values(&self, t: Tilt) -> Result<Vec<f64>, EstimateError> {
        let spec = &self.net.provenance.grid;
        let order = self.input_order() + if self.recentred() { recentre::EXTRA_ORDERS } else { 0 };
        let source = ExactCamera { cam: spec.camera };
        let mut p = t;
        for k in 0.. {
            let m =
                source.moments(&self.target, &grid_pose(p, spec.depth_m), order).map_err(|e| EstimateError::Reference(e.to_string()))?;
            let mu = CentralMoments::from_raw(&m)?;
            let (c_r_v, mu_v) = self.as_grid_sees(&mu)?;
            let cd_r_v = p.cd_r_c() * c_r_v;
            let label = yx_part(&cd_r_v);
            let (db, dg) = (t.beta - label.beta, t.gamma - label.gamma);
            if !self.recentred() || k == 4 || db.abs().max(dg.abs()) < 1e-10 {
                let phi = roll_of(&cd_r_v) + mu_v.alpha()?;
                let x_ref = features::compute(&mu_v, &self.net.inputs, &self.context())?;
                return Ok(std::iter::once(phi).chain(x_ref).collect());
            }
            p = Tilt::new(p.beta + db, p.gamma + dg);
        }
        unreachable!("the loop returns")
    }

    /// phi and x_ref at T (step 3): from the network file's table where it
    /// covers T, else exactly.
    fn reference_values(&self, t: Tilt) -> Result<Vec<f64>, EstimateError> {
        if let Some(table) = &self.net.reference {
            let mut out = vec![0.0; table.width];
            if table.lookup(t.beta, t.gamma, &mut out) {
                return Ok(out);
            }
        }
        self.exact_reference_values(t)
    }

    /// The range of readings a table should cover: the grid's, with its
    /// extra depths' wider range where it has them, degrees.
    pub fn reading_range_deg(&self) -> f64 {
        let g = &self.net.provenance.grid;
        if g.extra_depths_m.is_empty() { g.range_deg } else { g.range_deg.max(g.extra_range_deg) }
    }

    /// Tabulates the reference values over the readings kept
    /// ([`Self::reading_range_deg`] + [`RANGE_MARGIN_DEG`], one node beyond)
    /// at `step_deg`: what `train` stores in the network file.
    pub fn tabulate(&self, step_deg: f64) -> Result<ReferenceTable, TableError> {
        ReferenceTable::build(self.reading_range_deg() + RANGE_MARGIN_DEG, step_deg, 1 + self.net.inputs.len(), |b, g| {
            self.exact_reference_values(Tilt::new(b, g))
        })
    }

    /// Checks the file's table, if any, against the exact values at a few
    /// nodes (the centre and two off-diagonal ones): a table made for another
    /// grid or inputs, or edited, is refused.
    fn check_table(&self) -> Result<(), NnTiltError> {
        let Some(table) = &self.net.reference else { return Ok(()) };
        let bad = |m: String| NnTiltError::Table(m);
        table.check(self.net.inputs.len()).map_err(|e| bad(e.to_string()))?;
        let n = table.n;
        let norm = &self.net.network.input_norm;
        for (i, j) in [(n / 2, n / 2), (n / 4, 3 * n / 4), (3 * n / 4, n / 3)] {
            let ((b, g), stored) = table.node_at(i, j);
            let exact = self.exact_reference_values(Tilt::new(b, g)).map_err(|e| bad(e.to_string()))?;
            let dphi = (stored[0] - exact[0] + PI).rem_euclid(2.0 * PI) - PI;
            let dx = (1..table.width).map(|k| (norm.forward(k - 1, stored[k]) - norm.forward(k - 1, exact[k])).abs()).fold(0.0, f64::max);
            if dphi.abs() > 1e-5 || dx > 1e-4 {
                return Err(bad(format!(
                    "at ({:.1}, {:.1}) deg it holds phi {:.6}, inputs {:?}; the exact reference gives {:.6}, {:?}",
                    b.to_degrees(),
                    g.to_degrees(),
                    stored[0],
                    &stored[1..],
                    exact[0],
                    &exact[1..]
                )));
            }
        }
        Ok(())
    }

    /// Whether the reading T lies within the network's range (the grid's,
    /// [`Self::reading_range_deg`], plus [`RANGE_MARGIN_DEG`]).
    fn in_range(&self, t: Tilt) -> bool {
        let r = (self.reading_range_deg() + RANGE_MARGIN_DEG).to_radians();
        t.beta.abs() <= r && t.gamma.abs() <= r
    }

    /// Steps 3-4 for the reading T of the inputs x, read at orientation alpha_v.
    fn read(&self, t: Tilt, x: &[f64], alpha_v: f64) -> Result<Reading, EstimateError> {
        let r = self.reference_values(t)?;
        let (phi, x_ref) = (r[0], &r[1..]);
        let norm = &self.net.network.input_norm;
        let residual = self
            .net
            .inputs
            .iter()
            .enumerate()
            .filter(|(_, f)| **f != Feature::Sa)
            .map(|(k, _)| (norm.forward(k, x[k]) - norm.forward(k, x_ref[k])).powi(2))
            .sum::<f64>();
        Ok(Reading { t, theta: phi - alpha_v, residual })
    }
}

/// Whether an input changes sign when the principal frame turns by pi: the
/// odd-order principal-axis moments.
pub fn flips_under_half_turn(f: &Feature) -> bool {
    matches!(f, Feature::Pa(i, j) | Feature::Pd(i, j) if (i + j) % 2 == 1)
}

/// theta of R = Ry(gamma) Rx(beta) Rz(theta): with T = yx_part(R),
/// Rz(theta) = T^T R.
fn roll_of(r: &Rotation3<f64>) -> f64 {
    let rz = yx_part(r).cd_r_c().inverse() * r;
    rz.matrix()[(1, 0)].atan2(rz.matrix()[(0, 0)])
}

impl TiltEstimator for NnTilt {
    fn name(&self) -> String {
        let inputs = self.net.inputs.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(",");
        format!("nn{}:{inputs}", if self.recentred() { "(recentred)" } else { "" })
    }

    fn moment_order(&self) -> usize {
        if self.recentred() { 5 + recentre::EXTRA_ORDERS } else { 5 }
    }

    fn estimate(&self, view: &View<'_>) -> Result<Tilt, EstimateError> {
        let (c_r_v, mu_v) = self.as_grid_sees(view.mu)?;
        let alpha_v = mu_v.alpha()?;
        let x = features::compute(&mu_v, &self.net.inputs, &self.context())?;
        let flipped = self.net.inputs.iter().any(flips_under_half_turn).then(|| {
            let flipped: Vec<f64> = self.net.inputs.iter().zip(&x).map(|(f, v)| if flips_under_half_turn(f) { -v } else { *v }).collect();
            (self.from_inputs(&flipped), flipped, alpha_v + PI)
        });
        let mut readings: Vec<(Tilt, Vec<f64>, f64)> = std::iter::once((self.from_inputs(&x), x, alpha_v)).chain(flipped).collect();
        // Readings beyond the network's range are extrapolations: kept only
        // when no reading lies within it.
        if readings.iter().any(|r| self.in_range(r.0)) {
            readings.retain(|r| self.in_range(r.0));
        }
        let mut best: Option<Reading> = None;
        for (t, x, alpha) in &readings {
            let r = self.read(*t, x, *alpha)?;
            if best.is_none_or(|b| r.residual < b.residual) {
                best = Some(r);
            }
        }
        let best = best.expect("at least one reading");
        let cd_r_c = best.t.cd_r_c() * Rotation3::from_axis_angle(&Vector3::z_axis(), best.theta) * c_r_v.inverse();
        let (tilt, _) = euler_of(&cd_r_c);
        if !(tilt.beta.is_finite() && tilt.gamma.is_finite()) {
            return Err(EstimateError::Reference("non-finite tilt".into()));
        }
        Ok(tilt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roll_of_inverts_the_decomposition() {
        let r = Tilt::from_deg(20.0, -33.0).cd_r_c() * Rotation3::from_axis_angle(&Vector3::z_axis(), 1.1);
        assert!((roll_of(&r) - 1.1).abs() < 1e-13);
    }
}
