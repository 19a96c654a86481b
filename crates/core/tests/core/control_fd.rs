//! The stacked interaction matrices of both feature sets against finite
//! differences of the features of an exactly re-projected polygon. For the
//! paper's set, beta and gamma are the true angles of cd_R_c = c_R_o^T (the
//! target is fronto-parallel in the desired frame).

use crate::common;

use common::{Rng, moved, plane_of, project, random_polygon, random_pose};
use moment_servo_core::control::tahri::{self, InvariantPair};
use moment_servo_core::control::{paper_features, paper_interaction};
use moment_servo_core::estimator::Tilt;
use moment_servo_core::estimator::depth::plane_paper;
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::robot::se3::Zyx;
use nalgebra::{Isometry3, Matrix6, Point3, Vector6};

fn mu_of(c_t_o: &Isometry3<f64>, obj: &[Point3<f64>]) -> CentralMoments {
    CentralMoments::from_polygon(&project(c_t_o, obj), 6).unwrap()
}

fn tilt(c_t_o: &Isometry3<f64>) -> (f64, f64) {
    let cd_r_c = c_t_o.rotation.to_rotation_matrix().transpose();
    let Zyx { gamma, beta, .. } = Zyx::of(&cd_r_c);
    (beta, gamma)
}

fn check(name: &str, f: impl Fn(&Isometry3<f64>) -> Vector6<f64>, l: &Matrix6<f64>, c_t_o: &Isometry3<f64>, z: f64) {
    let h = 1e-4;
    for k in 0..6 {
        let step = if k < 3 { h * z } else { h };
        let mut xi = [0.0; 6];
        xi[k] = 1.0;
        let g = |s: f64| f(&moved(c_t_o, &xi, s * step));
        let d = (g(1.0) - g(-1.0)) * 8.0 - (g(2.0) - g(-2.0));
        let d = d / (12.0 * step);
        for r in 0..6 {
            // Relative to the row's largest entry, as in tests/interaction_fd.rs.
            let scale = l.row(r).amax().max(1e-300);
            assert!((l[(r, k)] - d[r]).abs() < 1e-6 * scale, "{name}: L[{r}][{k}] = {} vs fd {}", l[(r, k)], d[r]);
        }
    }
}

#[test]
fn stacked_matrices_match_finite_differences() {
    let mut rng = Rng(4242);
    let mut n = 0;
    while n < 25 {
        let r = rng.uniform(0.01, 0.03);
        let obj = random_polygon(&mut rng, 9, r);
        let z = rng.uniform(0.1, 0.5);
        let c_t_o = random_pose(&mut rng, z, 35.0, 0.2);
        let mu = mu_of(&c_t_o, &obj);
        if mu.alpha().map_or(true, |a| a.abs() > 1.4) {
            continue;
        }
        n += 1;
        let plane = plane_of(&c_t_o);
        let (beta, gamma) = tilt(&c_t_o);
        // The plane from the tilt and the distance is the true plane.
        let n_c = c_t_o.rotation * nalgebra::Vector3::z();
        let d = n_c.dot(&c_t_o.translation.vector);
        let p2 = plane_paper(Tilt::new(beta, gamma), d);
        assert!((p2.a - plane.a).abs() < 1e-9 && (p2.b - plane.b).abs() < 1e-9 && (p2.c - plane.c).abs() < 1e-9);

        let l = paper_interaction(&mu, &plane, beta, gamma, 1.0, 1.0).unwrap();
        let feat = |p: &Isometry3<f64>| {
            let (b, g) = tilt(p);
            paper_features(&mu_of(p, &obj), b, g, 1.0, 1.0).unwrap()
        };
        check("paper", feat, &l, &c_t_o, z);

        let (a_star, z_star) = (0.01, 0.1);
        let lt = tahri::interaction(&mu, &plane, InvariantPair::WHALE, a_star, z_star).unwrap();
        let ft = |p: &Isometry3<f64>| tahri::features(&mu_of(p, &obj), InvariantPair::WHALE, a_star, z_star).unwrap();
        check("tahri2005", ft, &lt, &c_t_o, z);

        // S_x, S_y in the invariants' slots (the baseline's choice for centrally symmetric objects).
        let ls = tahri::interaction(&mu, &plane, InvariantPair::SXSY, a_star, z_star).unwrap();
        let fs = |p: &Isometry3<f64>| tahri::features(&mu_of(p, &obj), InvariantPair::SXSY, a_star, z_star).unwrap();
        check("tahri2005-sxsy", fs, &ls, &c_t_o, z);
    }
}
