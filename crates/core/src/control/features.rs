//! The paper's features s = [x_g, y_g, a, m_x, m_y, alpha] and their stacked
//! interaction matrix (the paper's eq. 18, with the m_x, m_y rows replaced by
//! the exact ones: see [`interaction_tilt_rows`]).

use super::ControlError;
use crate::moments::CentralMoments;
use crate::moments::interaction::{Row, l_alpha, l_area, l_xg, l_yg};
use crate::plane::Plane;
use nalgebra::{Matrix6, Vector6};

/// The rows of m_x = c_x beta and m_y = c_y gamma, where cd_R_c = Rz(alpha)
/// Ry(gamma) Rx(beta) is the camera's rotation relative to the desired camera.
///
/// With the camera's angular velocity w in its own frame, d(cd_R_c)/dt =
/// cd_R_c \[w\]x, and the ZYX Euler rates are (body-rate kinematics):
///
/// ```text
/// beta'  = w_x + (w_y sin(beta) + w_z cos(beta)) tan(gamma)
/// gamma' = w_y cos(beta) - w_z sin(beta)
/// ```
///
/// **Deviation from the paper**: its eq. 18 gives these rows as c_x and c_y
/// times the first two rows of R_xyz, which is not the derivative of the
/// angles (docs/explanation/paper.md, "The tilt rows of the interaction matrix"); the two agree only at beta = gamma = 0 (eq. 19).
/// These rows are checked against finite differences in the tests.
pub fn interaction_tilt_rows(beta: f64, gamma: f64, cx: f64, cy: f64) -> (Row, Row) {
    let (sb, cb, tg) = (beta.sin(), beta.cos(), gamma.tan());
    (Row::from_row_slice(&[0.0, 0.0, 0.0, cx, cx * sb * tg, cx * cb * tg]), Row::from_row_slice(&[0.0, 0.0, 0.0, 0.0, cy * cb, -cy * sb]))
}

/// s = [x_g, y_g, a, c_x beta, c_y gamma, alpha].
pub fn paper_features(mu: &CentralMoments, beta: f64, gamma: f64, cx: f64, cy: f64) -> Result<Vector6<f64>, ControlError> {
    let alpha = mu.alpha()?;
    Ok(Vector6::new(mu.xg(), mu.yg(), mu.area(), cx * beta, cy * gamma, alpha))
}

/// The stacked interaction matrix of [`paper_features`] (eq. 18, exact tilt rows).
pub fn paper_interaction(
    mu: &CentralMoments,
    plane: &Plane,
    beta: f64,
    gamma: f64,
    cx: f64,
    cy: f64,
) -> Result<Matrix6<f64>, ControlError> {
    let (lmx, lmy) = interaction_tilt_rows(beta, gamma, cx, cy);
    Ok(Matrix6::from_rows(&[l_xg(mu, plane)?, l_yg(mu, plane)?, l_area(mu, plane), lmx, lmy, l_alpha(mu, plane)?]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::se3::Zyx;
    use nalgebra::{Rotation3, Vector3};

    fn rzyx(alpha: f64, gamma: f64, beta: f64) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), alpha)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), gamma)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), beta)
    }

    #[test]
    fn euler_round_trip() {
        let Zyx { alpha: a, gamma: g, beta: b } = Zyx::of(&rzyx(0.7, -0.5, 0.3));
        assert!((a - 0.7).abs() < 1e-14 && (g + 0.5).abs() < 1e-14 && (b - 0.3).abs() < 1e-14);
    }

    /// The tilt rows against finite differences of the angles of cd_R_c exp([w] h).
    #[test]
    fn tilt_rows_match_finite_differences() {
        for &(alpha, gamma, beta) in &[(0.3, 0.6, -0.5), (-1.2, -0.7, 0.66), (0.0, 0.0, 0.0), (2.0, 0.2, 0.1)] {
            let r = rzyx(alpha, gamma, beta);
            let (lb, lg) = interaction_tilt_rows(beta, gamma, 1.0, 1.0);
            let h = 1e-6;
            for k in 0..3 {
                let mut w = Vector3::zeros();
                w[k] = h;
                let Zyx { gamma: gp, beta: bp, .. } = Zyx::of(&(r * Rotation3::new(w)));
                let Zyx { gamma: gm, beta: bm, .. } = Zyx::of(&(r * Rotation3::new(-w)));
                assert!(((bp - bm) / (2.0 * h) - lb[3 + k]).abs() < 1e-8, "beta row, w{k}");
                assert!(((gp - gm) / (2.0 * h) - lg[3 + k]).abs() < 1e-8, "gamma row, w{k}");
            }
        }
    }

    /// The paper's rows (first two rows of R_xyz) differ from the derivative away from zero tilt.
    #[test]
    fn papers_tilt_rows_are_not_the_derivative() {
        let (alpha, gamma, beta) = (0.5f64, 0.4f64, -0.3f64);
        let paper_wy = beta.sin() * gamma.sin() * alpha.cos() - beta.cos() * alpha.sin();
        let (lb, _) = interaction_tilt_rows(beta, gamma, 1.0, 1.0);
        assert!((paper_wy - lb[4]).abs() > 0.1);
    }
}
