//! What the controller sees of a region: every moment quantity and its
//! interaction matrix, gathered in one serializable report.

use moment_servo_core::camera::NormalizedPoint;
use moment_servo_core::moments::interaction::{Row, l_alpha, l_area, l_invariants, l_xg, l_yg};
use moment_servo_core::moments::{CentralMoments, Invariants, MomentError, Moments};
use moment_servo_core::plane::Plane;
use serde::Serialize;

/// Order of the moments the report computes: the interaction of the
/// fifth-order invariants needs sixth-order moments.
pub const REPORT_ORDER: usize = 6;
/// Highest order of the moments the report lists.
pub const LISTED_ORDER: usize = 5;

/// Interaction-matrix rows of the report, twist order [vx, vy, vz, wx, wy, wz].
#[derive(Debug, Clone, Serialize)]
pub struct ReportL {
    pub xg: [f64; 6],
    pub yg: [f64; 6],
    pub a: [f64; 6],
    /// `None` where alpha is ill-defined.
    pub alpha: Option<[f64; 6]>,
    pub c: Vec<[f64; 6]>,
}

/// The `inspect` report. Field names are the JSON keys. A c_k that is 0/0
/// (centrally symmetric shapes, docs/explanation/paper.md, "Rotation invariants cannot read the star") is NaN, written `null`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// m\[i\]\[j\] = m_ij for i + j <= 5.
    pub m: Vec<Vec<f64>>,
    /// mu\[i\]\[j\] = mu_ij for i + j <= 5.
    pub mu: Vec<Vec<f64>>,
    pub xg: f64,
    pub yg: f64,
    pub a: f64,
    /// Radians; `None` where ill-defined.
    pub alpha: Option<f64>,
    /// I_1..I_15.
    #[serde(rename = "I")]
    pub invariants: Vec<f64>,
    /// c_1..c_10.
    pub c: Vec<f64>,
    #[serde(rename = "L")]
    pub l: ReportL,
}

fn arr(r: Row) -> [f64; 6] {
    std::array::from_fn(|k| r[k])
}

impl Report {
    /// From raw moments of order >= 6 (central moments by the binomial expansion).
    pub fn from_moments(m: &Moments, plane: &Plane) -> Result<Self, MomentError> {
        let mu = CentralMoments::from_raw(m)?;
        Self::from_parts(m, &mu, plane)
    }

    /// From a polygon, exactly (central moments from the centred polygon).
    pub fn from_polygon(vertices: &[NormalizedPoint], plane: &Plane) -> Result<Self, MomentError> {
        let m = Moments::from_polygon(vertices, REPORT_ORDER)?;
        let mu = CentralMoments::from_polygon(vertices, REPORT_ORDER)?;
        Self::from_parts(&m, &mu, plane)
    }

    /// From raw moments and the central moments of the same region, both of
    /// order >= 6 (the two constructors above, or a caller's own).
    pub fn from_parts(m: &Moments, mu: &CentralMoments, plane: &Plane) -> Result<Self, MomentError> {
        mu.require_order(REPORT_ORDER)?;
        let inv = Invariants::from_central(mu)?;
        let (_, lc) = l_invariants(mu, plane)?;
        let alpha = mu.alpha().ok();
        Ok(Self {
            m: m.rows(LISTED_ORDER),
            mu: mu.rows(LISTED_ORDER),
            xg: mu.xg(),
            yg: mu.yg(),
            a: mu.area(),
            alpha,
            invariants: inv.i.to_vec(),
            c: inv.c().to_vec(),
            l: ReportL {
                xg: arr(l_xg(mu, plane)?),
                yg: arr(l_yg(mu, plane)?),
                a: arr(l_area(mu, plane)),
                alpha: alpha.and(l_alpha(mu, plane).ok()).map(arr),
                c: lc.into_iter().map(arr).collect(),
            },
        })
    }

    /// A plain-text table for a person.
    pub fn to_table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "area a = m00      {:.9e}", self.a);
        let _ = writeln!(s, "centroid x_g, y_g {:.9e}, {:.9e}", self.xg, self.yg);
        match self.alpha {
            Some(a) => {
                let _ = writeln!(s, "alpha             {:.9e} rad ({:.6} deg)", a, a.to_degrees());
            }
            None => {
                let _ = writeln!(s, "alpha             ill-defined (principal axes undetermined)");
            }
        }
        let _ = writeln!(s, "\n{:<4} {:>22} {:>22}", "ij", "m_ij", "mu_ij");
        for (i, (mr, ur)) in self.m.iter().zip(&self.mu).enumerate() {
            for (j, (mv, uv)) in mr.iter().zip(ur).enumerate() {
                let _ = writeln!(s, "{i}{j}   {mv:>22.12e} {uv:>22.12e}");
            }
        }
        let _ = writeln!(s, "\ninvariants");
        for (k, v) in self.invariants.iter().enumerate() {
            let _ = writeln!(s, "  I{:<3} {:>22.12e}", k + 1, v);
        }
        for (k, v) in self.c.iter().enumerate() {
            let _ = writeln!(s, "  c{:<3} {:>22.12e}", k + 1, v);
        }
        let _ = writeln!(s, "\ninteraction rows {:>13} {:>13} {:>13} {:>13} {:>13} {:>13}", "vx", "vy", "vz", "wx", "wy", "wz");
        let mut line = |name: &str, r: &[f64; 6]| {
            let _ = write!(s, "  L_{name:<13}");
            for v in r {
                let _ = write!(s, " {v:>13.6e}");
            }
            s.push('\n');
        };
        line("xg", &self.l.xg);
        line("yg", &self.l.yg);
        line("a", &self.l.a);
        if let Some(r) = &self.l.alpha {
            line("alpha", r);
        }
        for (k, r) in self.l.c.iter().enumerate() {
            line(&format!("c{}", k + 1), r);
        }
        s
    }
}
