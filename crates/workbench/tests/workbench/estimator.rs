//! The tilt estimator against fresh renders: the shipped networks on a coarse
//! grid they were not trained on, the star's sign ambiguity under rotation
//! invariants (docs/explanation/paper.md, "Rotation invariants cannot read the star"), the whale's double point of c1..c4, and the
//! estimator's analytic twin.

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::estimator::pose::{grid_pose, view_pose};
use moment_servo_core::estimator::{Feature, NetFile, NnTilt, Tilt, TiltEstimator, TrueTilt, View, features};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::target::Target;
use moment_servo_workbench::eval::{ErrorStats, Placement, evaluate};
use moment_servo_workbench::grid::{generate, sha256_hex};

fn net(name: &str) -> NetFile {
    NetFile::read(&moment_servo_core::data_dir().join("scenes/nets").join(format!("{name}.json"))).unwrap()
}

fn source() -> ExactCamera {
    ExactCamera { cam: Intrinsics::default() }
}

fn central(t: &Target, tilt: Tilt, order: usize) -> CentralMoments {
    CentralMoments::from_raw(&source().moments(t, &grid_pose(tilt, 0.1), order).unwrap()).unwrap()
}

/// 16 x 16 views at -37.5, -32.5, ..., 37.5 degrees: between the training
/// grid's points.
fn coarse_axis() -> Vec<f64> {
    (0..16).map(|k| -37.5 + 5.0 * k as f64).collect()
}

#[test]
fn shipped_networks_read_a_fresh_coarse_grid() {
    for name in ["star", "whale"] {
        let est = NnTilt::new(net(name)).unwrap();
        let target = Target::by_name(name).unwrap();
        let at = Placement { x_px: 0.0, y_px: 0.0, depth_m: 0.1 };
        let p = evaluate(&est, &target, &source(), &coarse_axis(), at, &|| {}).unwrap();
        let s = ErrorStats::of(&p);
        assert!(s.max_beta_deg <= 0.2 && s.max_gamma_deg <= 0.2, "{name}: {s:?}");
        assert!(s.rms_beta_deg <= 0.05 && s.rms_gamma_deg <= 0.05, "{name}: {s:?}");
    }
}

/// The provenance's hash is the hash of the grid this build renders for the
/// same spec: the shipped networks were trained on exactly that grid.
#[test]
fn shipped_networks_name_the_grid_this_build_renders() {
    for name in ["star", "whale"] {
        let n = net(name);
        let target = Target::by_name(name).unwrap();
        let grid = generate(&n.provenance.grid, &target, &ExactCamera { cam: n.provenance.grid.camera }, &|| {}).unwrap();
        assert_eq!(
            sha256_hex(grid.to_csv().as_bytes()),
            n.provenance.grid_sha256,
            "{name}: the shipped network was trained on another grid; rerun scenes/nets/make.sh"
        );
    }
}

#[test]
fn shipped_networks_read_views_off_the_training_manifold() {
    let axis: Vec<f64> = (0..8).map(|k| -35.0 + 10.0 * k as f64).collect();
    for (name, x_px, y_px, z, max_deg) in [("whale", 0.0, 0.0, 0.45, 0.5), ("star", 0.0, 0.0, 0.45, 2.0), ("whale", 100.0, -60.0, 0.1, 1.0)]
    {
        let est = NnTilt::new(net(name)).unwrap();
        let target = Target::by_name(name).unwrap();
        let p = evaluate(&est, &target, &source(), &axis, Placement { x_px, y_px, depth_m: z }, &|| {}).unwrap();
        let s = ErrorStats::of(&p);
        assert!(s.max_beta_deg <= max_deg && s.max_gamma_deg <= max_deg, "{name} at ({x_px}, {y_px}) px, {z} m: {s:?}");
    }
}

/// Trap 5: every rotation invariant of the centrally symmetric star is the
/// same at (beta, gamma) and (-beta, -gamma); the principal-axis moments
/// (alpha within +-90 degrees) are not.
#[test]
fn star_invariants_cannot_tell_the_sign_of_the_tilt() {
    let star = Target::star().unwrap();
    let ctx = features::Context::NONE;
    for (b, g) in [(10.0, 20.0), (-30.0, 5.0), (3.0, -35.0)] {
        let t = Tilt::from_deg(b, g);
        let (p, q) = (central(&star, t, 5), central(&star, t.opposite(), 5));
        let cp = features::compute(&p, &Feature::paper(), &ctx).unwrap();
        let cq = features::compute(&q, &Feature::paper(), &ctx).unwrap();
        for (a, b) in cp.iter().zip(&cq) {
            assert!((a - b).abs() <= 1e-9 * a.abs().max(1.0), "c at ({b}, {g}): {cp:?} vs {cq:?}");
        }
        let pp = features::compute(&p, &Feature::principal(), &ctx).unwrap();
        let pq = features::compute(&q, &Feature::principal(), &ctx).unwrap();
        assert!((pp[2] + pq[2]).abs() < 1e-9 * pp[2].abs() && pp[2].abs() > 1e-6, "pa30 flips sign: {pp:?} {pq:?}");
    }
}

/// c1..c4 of our whale are the same at two tilts 24 degrees apart (a double
/// point of the map (beta, gamma) -> (c1..c4), found by `train --check` and
/// refined): no network on the paper's inputs can be right at both.
#[test]
fn whale_paper_inputs_have_a_double_point() {
    let whale = Target::whale().unwrap();
    let ctx = features::Context::NONE;
    let c = |b: f64, g: f64| features::compute(&central(&whale, Tilt::from_deg(b, g), 5), &Feature::paper(), &ctx).unwrap();
    let (p, q) = (c(-13.700032, -37.900864), c(9.540288, -34.947584));
    for (a, b) in p.iter().zip(&q) {
        assert!((a - b).abs() < 1e-5 * a.abs().max(0.1), "{p:?} vs {q:?}");
    }
    // ... while 1 degree from either point they already differ by 1e-3.
    let r = c(-12.7, -37.9);
    assert!(p.iter().zip(&r).any(|(a, b)| (a - b).abs() > 1e-3 * a.abs().max(0.1)));
}

#[test]
fn the_analytic_twin_returns_the_true_angles() {
    let whale = Target::whale().unwrap();
    let t = Tilt::from_deg(17.0, -23.0);
    let pose = view_pose(t, 0.05, -0.02, 0.3);
    let mu = CentralMoments::from_raw(&source().moments(&whale, &pose, 5).unwrap()).unwrap();
    let got = TrueTilt.estimate(&View { mu: &mu, c_t_o: Some(&pose) }).unwrap();
    assert!((got.beta - t.beta).abs() < 1e-12 && (got.gamma - t.gamma).abs() < 1e-12);
    assert!(TrueTilt.estimate(&View { mu: &mu, c_t_o: None }).is_err());
    // The network and its twin agree on this view to a fraction of a degree.
    let nn = NnTilt::new(net("whale")).unwrap();
    let mu11 = CentralMoments::from_raw(&source().moments(&whale, &pose, nn.moment_order()).unwrap()).unwrap();
    let e = nn.estimate(&View { mu: &mu11, c_t_o: None }).unwrap();
    assert!((e.beta - t.beta).abs().to_degrees() < 0.5 && (e.gamma - t.gamma).abs().to_degrees() < 0.5, "{e:?}");
}

/// Depth of the target's centre from the area (corrected eq. 23), without and
/// with the tilt factor, and the plane from the tilt and that depth, against
/// the truth, for views centred at 0.1..0.6 m with tilts up to 35 degrees.
#[test]
fn depth_and_plane_from_area_and_tilt() {
    use moment_servo_core::estimator::GridSpec;
    use moment_servo_core::estimator::depth::{depth_from_area, depth_from_area_tilted, plane_through_centre, ratio_cosine};
    let whale = Target::whale().unwrap();
    let spec = GridSpec::paper("whale", Intrinsics::default());
    let grid = generate(&spec, &whale, &source(), &|| {}).unwrap();
    let table = moment_servo_workbench::grid::ratio_table(&grid).unwrap();
    let a_d = central(&whale, Tilt::ZERO, 5).area();
    let (mut e_plain, mut e_cos, mut e_table, mut e_plane) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for &z in &[0.1, 0.2, 0.45, 0.6] {
        for &(b, g) in &[(0.0, 0.0), (20.0, -10.0), (-35.0, 30.0), (12.5, 35.0)] {
            let t = Tilt::from_deg(b, g);
            let pose = view_pose(t, 0.0, 0.0, z);
            let mu = CentralMoments::from_raw(&source().moments(&whale, &pose, 5).unwrap()).unwrap();
            let rel = |zz: f64| (zz - z).abs() / z;
            e_plain = e_plain.max(rel(depth_from_area(mu.area(), a_d, 0.1)));
            e_cos = e_cos.max(rel(depth_from_area_tilted(mu.area(), a_d, 0.1, ratio_cosine(t))));
            let zg = depth_from_area_tilted(mu.area(), a_d, 0.1, table.ratio(t));
            e_table = e_table.max(rel(zg));
            // The plane from the tilt and the estimated depth, at the target's centre.
            let p = plane_through_centre(t, zg, mu.xg(), mu.yg());
            let c = pose.translation.vector;
            e_plane = e_plane.max((1.0 / p.inverse_depth(c.x / c.z, c.y / c.z) - c.z).abs() / c.z);
        }
    }
    eprintln!(
        "depth from area, max relative error: eq. 23 {e_plain:.2e}, x cos b cos g {e_cos:.2e}, x grid ratio {e_table:.2e}; plane at the centre {e_plane:.2e}"
    );
    // Measured: 1.9e-1, 4.0e-3, 3.9e-3, 5.4e-3. The grid's ratio is exact at
    // Z_d only; farther away perspective enlarges the near side less, and the
    // ratio tends to cos b cos g.
    assert!(e_plain > 0.1, "the tilt factor matters: {e_plain}");
    assert!(e_cos < 1e-2 && e_table < 6e-3 && e_plane < 8e-3, "{e_cos} {e_table} {e_plane}");
}

/// Any view the loop meets: rolled about the optical axis (up to +-170 deg,
/// past the +-90 deg where the principal frame turns by pi), off-centre, and
/// farther than Z_d. The network was trained on none of these; the
/// estimator reads them through the virtual re-centring and the roll of the
/// image (estimator::nn), to within the networks' off-manifold accuracy.
/// (Past a total tilt of 40 deg the star's network, trained on +-40 deg at
/// Z_d only, extrapolates: up to 1.05 deg off at 45 deg, measured.)
#[test]
fn rolled_off_centre_views_read_their_zyx_tilt() {
    use moment_servo_core::estimator::pose::tilt_of_pose;
    use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
    let mut rng = moment_servo_core::rng::SplitMix64::new(7);
    for name in ["star", "whale"] {
        let est = NnTilt::new(net(name)).unwrap();
        let exact = NnTilt::new(NetFile { reference: None, ..net(name) }).unwrap();
        let target = Target::by_name(name).unwrap();
        let (mut worst, mut sum, n) = (0.0f64, 0.0, 60);
        let mut table_vs_exact = 0.0f64;
        for _ in 0..n {
            // Within the grid's reach: a rolled view's network reading is
            // the yx part of its rotation, whose angles are bounded by the
            // total tilt acos(cos b cos g); re-centring adds up to ~6 deg.
            let (b, g) = loop {
                let (b, g) = (rng.uniform(-34.0, 34.0), rng.uniform(-34.0, 34.0));
                if (b.to_radians().cos() * g.to_radians().cos()).acos().to_degrees() <= 34.0 {
                    break (b, g);
                }
            };
            let roll = rng.uniform(-170.0, 170.0);
            let z = rng.uniform(0.1, 0.25); // the loop nears Z_d = 0.1 m from afar
            let (x, y) = (rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08));
            let cd_r_c = Rotation3::from_axis_angle(&Vector3::z_axis(), roll.to_radians()) * Tilt::from_deg(b, g).cd_r_c();
            let c_t_o = Isometry3::from_parts(Translation3::new(z * x, z * y, z), UnitQuaternion::from_rotation_matrix(&cd_r_c.inverse()));
            let (truth, _) = tilt_of_pose(&c_t_o);
            let mu = CentralMoments::from_raw(&source().moments(&target, &c_t_o, est.moment_order()).unwrap()).unwrap();
            let t = est.estimate(&View { mu: &mu, c_t_o: None }).unwrap();
            let e = (t.beta - truth.beta).abs().max((t.gamma - truth.gamma).abs()).to_degrees();
            worst = worst.max(e);
            sum += e * e;
            let t_exact = exact.estimate(&View { mu: &mu, c_t_o: None }).unwrap();
            table_vs_exact = table_vs_exact.max((t.beta - t_exact.beta).abs().max((t.gamma - t_exact.gamma).abs()).to_degrees());
        }
        eprintln!(
            "{name}: rolled off-centre views, max error {worst:.3} deg, RMS {:.3} deg; table vs exact reference: max {table_vs_exact:.2e} deg",
            (sum / n as f64).sqrt()
        );
        assert!(worst < 0.7, "{name}: {worst} deg");
        assert!(table_vs_exact < 1e-3, "{name}: the table moves estimates by {table_vs_exact} deg");
    }
}

/// Each shipped network carries its reference table (estimator::reference),
/// and the table gives what the exact reference views give: phi, the sum
/// theta_ref + alpha_ref, and (where the estimator compares readings) the
/// reference inputs, over the whole range of readings it keeps.
#[test]
fn shipped_tables_match_the_exact_reference() {
    use moment_servo_core::estimator::nn::{RANGE_MARGIN_DEG, flips_under_half_turn};
    use std::f64::consts::PI;
    let mut rng = moment_servo_core::rng::SplitMix64::new(11);
    for name in ["star", "whale", "star_paper", "whale_paper"] {
        let est = NnTilt::new(net(name)).unwrap();
        let table = est.net.reference.as_ref().expect("shipped with a reference table");
        let compares = est.net.inputs.iter().any(flips_under_half_turn);
        let norm = &est.net.network.input_norm;
        let r = est.reading_range_deg() + RANGE_MARGIN_DEG;
        let (mut phi_err, mut x_err, mut refused, n) = (0.0f64, 0.0f64, 0, 300);
        let mut out = vec![0.0; table.width];
        for _ in 0..n {
            let t = Tilt::from_deg(rng.uniform(-r, r), rng.uniform(-r, r));
            let exact = est.exact_reference_values(t).unwrap();
            if !table.lookup(t.beta, t.gamma, &mut out) {
                // Only where the star's image orientation is all but
                // undefined: tilted ~55 deg about its long axis, its second
                // moments are nearly isotropic.
                let total = (t.beta.cos() * t.gamma.cos()).acos().to_degrees();
                assert!(name.starts_with("star") && total > 47.0, "{name}: refused at {t:?}");
                refused += 1;
                continue;
            }
            phi_err = phi_err.max(((out[0] - exact[0] + PI).rem_euclid(2.0 * PI) - PI).abs());
            if compares {
                for k in 1..table.width {
                    x_err = x_err.max((norm.forward(k - 1, out[k]) - norm.forward(k - 1, exact[k])).abs());
                }
            }
        }
        eprintln!(
            "{name}: table vs exact over +-{r} deg: phi max {phi_err:.2e} rad, inputs max {x_err:.2e} (normalized), {refused}/{n} left to the exact path"
        );
        assert!(phi_err < 2e-4 && x_err < 1e-3, "{name}: phi {phi_err}, inputs {x_err}");
        assert!(refused <= n / 50, "{name}: {refused} refused");
    }
}

/// A table made for another network, or one that does not fit its network,
/// is refused when the estimator is made.
#[test]
fn a_table_from_another_network_is_refused() {
    let mut star = net("star_paper");
    star.reference = net("whale_paper").reference;
    let err = NnTilt::new(star).unwrap_err().to_string();
    assert!(err.contains("reference table") && err.contains("the exact reference gives"), "{err}");
    let mut whale = net("whale");
    whale.reference = net("star").reference;
    let err = NnTilt::new(whale).unwrap_err().to_string();
    assert!(err.contains("7 values per node for a network with 7 inputs (expected 8)"), "{err}");
}
