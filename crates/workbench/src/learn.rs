//! From an outline to a tilt network in one call: what `moment-servo learn`
//! does. The recipe (inputs, re-centring, extra depths, epochs) is chosen
//! from the outline itself ([`Recipe::choose`]), and an outline whose
//! moments cannot give the tilt, or whose orientation alpha is undefined, is
//! refused before any training ([`verdict`]).
//!
//! The stages, each a call so that a caller can time it and show progress:
//!
//! 1. [`Plan::new`]: read and check the outline ([`outline`]), measure its
//!    shape ([`ShapeFacts`]), judge it ([`verdict::of_shape`]), choose the
//!    recipe, and check that every view of the grid sees it whole.
//! 2. [`Plan::grid`]: the training grid ([`crate::grid::generate`], exact
//!    polygon moments).
//! 3. [`Plan::check_grid`]: the separability of the recipe's inputs on that
//!    grid ([`crate::separability`]), judged by [`verdict::of_grid`].
//! 4. [`Plan::train`]: Levenberg-Marquardt ([`crate::fit`]), the reference
//!    table, and the outline stored in the network file, so that the file
//!    needs no target file.
//! 5. [`Plan::evaluate`]: the errors on the half-step grid and at the desired
//!    view ([`crate::eval`]).
//!
//! A target turned about its normal keeps every reading of (beta, gamma): a
//! left factor Rz(a) of cd_R_c = Rz(alpha) Ry(gamma) Rx(beta) changes only
//! alpha (the paper's eq. 11 order). So an outline whose major axis is far
//! from x is learned turned onto x, where the principal frame of every grid
//! view stays inside alpha in (-90, 90] and the odd inputs never change sign
//! across the grid; the network file stores the turned outline.

pub mod generate;
pub mod outline;
pub mod verdict;

use crate::eval::{ErrorStats, EvalError, EvalPoint, Placement, evaluate, half_step_axis};
use crate::fit::{self, AddTableError, FitError, fit_grid_with};
use crate::grid::{Grid, GridError, GridSpec, generate, sha256_hex};
use crate::separability::{self, Separability};
use crate::train::TrainConfig;
use moment_servo_core::camera::{Intrinsics, NormalizedPoint};
use moment_servo_core::estimator::pose::{Tilt, grid_pose};
use moment_servo_core::estimator::{Feature, NetFile, NnTilt, NnTiltError, TiltEstimator};
use moment_servo_core::moments::{CentralMoments, MomentError};
use moment_servo_core::source::ExactCamera;
use moment_servo_core::target::{Target, project_polygon};
pub use outline::{Outline, OutlineError};
use thiserror::Error;
pub use verdict::{Level, Verdict};

/// Why `learn` made no network.
#[derive(Debug, Error)]
pub enum LearnError {
    #[error(transparent)]
    Outline(#[from] OutlineError),
    #[error("{path}: {source}")]
    Moments { path: String, source: MomentError },
    #[error("{path}: {verdict}")]
    Refused { path: String, verdict: Verdict },
    #[error("the options: {0}")]
    Options(String),
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(transparent)]
    Fit(#[from] FitError),
    #[error(transparent)]
    Table(#[from] AddTableError),
    #[error("the learned network: {0}")]
    Estimator(#[from] NnTiltError),
    #[error(transparent)]
    Eval(#[from] EvalError),
}

/// What `learn` is asked for; [`Default`] is the paper's grid (+-40 deg at
/// 1 deg, Z_d = 0.1 m) with the depths 0.1..0.6 m of the shipped whale.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub camera: Intrinsics,
    /// Z_d, metres.
    pub depth_m: f64,
    /// The depths the network should read, metres: trained on where the
    /// outline has no central symmetry ([`Recipe::choose`]).
    pub depth_range_m: (f64, f64),
    /// The grid's beta and gamma run over [-range, range] at step.
    pub range_deg: f64,
    pub step_deg: f64,
    /// Hidden units.
    pub hidden: usize,
    /// Epochs; `None` takes the recipe's.
    pub max_epochs: Option<usize>,
    /// Wall-clock budget of the training, seconds.
    pub time_limit_s: f64,
    pub seed: u64,
    /// Spacing of the stored reference table, degrees.
    pub table_step_deg: f64,
    /// Train an outline judged [`Level::Refuse`] all the same (the network
    /// file then records the verdict in its `trained_by`).
    pub force: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            camera: Intrinsics::default(),
            depth_m: 0.1,
            depth_range_m: (0.1, 0.6),
            range_deg: 40.0,
            step_deg: 1.0,
            hidden: 40,
            max_epochs: None,
            time_limit_s: 600.0,
            seed: 1,
            table_step_deg: 1.0,
            force: false,
        }
    }
}

/// The outline's shape as its moments see it, in the object plane (the
/// desired view up to scale).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeFacts {
    pub vertices: usize,
    /// Area at the desired view, pixels.
    pub area_px: f64,
    /// e = sqrt((mu20 - mu02)^2 + 4 mu11^2) / (mu20 + mu02) (Chaumette 2004).
    pub eccentricity: f64,
    /// lambda1 / lambda2 of the principal second moments, (1 + e) / (1 - e).
    pub elongation: f64,
    /// Orientation of the major axis in the object plane, degrees in (-90, 90].
    pub alpha_deg: f64,
    /// The third-order asymmetry |mu_3| a^(1/2) / (mu20 + mu02)^(3/2), |mu_3|
    /// the norm of (mu30, mu21, mu12, mu03), a the area (scale-free): 0 for
    /// a centrally symmetric outline.
    pub asymmetry: f64,
    /// Whether the outline is its own image under a half turn (odd moments
    /// zero to 1e-9 of their scale).
    pub centrally_symmetric: bool,
}

impl ShapeFacts {
    /// The facts of `target` (a polygon) seen at `depth_m` by `cam`.
    pub fn of(target: &Target, cam: &Intrinsics, depth_m: f64) -> Result<Self, MomentError> {
        let outline = target.polygon().unwrap_or(&[]);
        let pts: Vec<NormalizedPoint> = outline.iter().map(|p| NormalizedPoint::new(p.x, p.y)).collect();
        let mu = CentralMoments::from_polygon(&pts, 3)?;
        let e = mu.eccentricity();
        let s2 = mu.mu(2, 0) + mu.mu(0, 2);
        let odd = [(3, 0), (2, 1), (1, 2), (0, 3)].iter().map(|&(i, j)| mu.mu(i, j).powi(2)).sum::<f64>().sqrt();
        let asymmetry = odd * mu.area().sqrt() / s2.powf(1.5);
        Ok(Self {
            vertices: outline.len(),
            area_px: target.area_m2() / (depth_m * depth_m) * cam.px * cam.py,
            eccentricity: e,
            elongation: (1.0 + e) / (1.0 - e).max(1e-300),
            alpha_deg: (0.5 * f64::atan2(2.0 * mu.mu(1, 1), mu.mu(2, 0) - mu.mu(0, 2))).to_degrees(),
            asymmetry,
            centrally_symmetric: target.is_centrally_symmetric() || asymmetry < 1e-9,
        })
    }
}

/// How an outline is learned: what the grid records and what the network
/// reads. `why` says, one line each, what in the outline chose it.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    pub inputs: Vec<Feature>,
    pub recentre: bool,
    pub extra_depths_m: Vec<f64>,
    pub extra_step_deg: f64,
    pub extra_range_deg: f64,
    pub max_epochs: usize,
    /// The outline is learned turned by this angle about its centroid
    /// (degrees; see the module doc).
    pub turn_deg: f64,
    pub why: Vec<String>,
}

/// The smallest multiple of `step` at or above `x`.
fn multiple_above(x: f64, step: f64) -> f64 {
    (x / step - 1e-9).ceil() * step
}

/// The factors of [`depth_ladder`]: steps of 1.5 or 4/3.
const LADDER: [f64; 12] = [1.0, 1.5, 2.0, 3.0, 4.5, 6.0, 9.0, 12.0, 18.0, 24.0, 36.0, 48.0];

/// Depths Z_min x (1, 1.5, 2, 3, 4.5, 6, 9, ...) up to Z_max, and Z_max
/// itself: for 0.1..0.6 m the shipped whale's 0.1, 0.15, 0.2, 0.3, 0.45, 0.6.
pub fn depth_ladder(min_m: f64, max_m: f64) -> Vec<f64> {
    let mut v: Vec<f64> = LADDER.iter().map(|f| (min_m * f * 1e9).round() / 1e9).take_while(|&z| z <= max_m * (1.0 + 1e-9)).collect();
    if v.last().is_none_or(|&z| z < max_m * (1.0 - 1e-9)) {
        v.push(max_m);
    }
    v
}

impl Recipe {
    /// The recipe of an outline (docs/explanation/estimator.md, "The shipped
    /// networks", where the two shipped recipes are measured):
    ///
    /// - centrally symmetric: the star's. The odd moments come from the
    ///   perspective alone, so they are scaled to the training depth (`pd`,
    ///   which reads other depths to first order) and the grid is Z_d only,
    ///   widened by a coarser grid to the range + 12 degrees (a rolled view
    ///   reads the YX part of its rotation, which tilts further); 200 epochs.
    /// - otherwise: the whale's. The odd moments are the outline's own, with
    ///   a perspective part that grows with the angular size, so the network
    ///   reads the size cue `sa` and is trained at the depths of
    ///   [`depth_ladder`] too, to the range + 8 degrees; 300 epochs.
    ///
    /// Both re-centre the views. An outline whose major axis is more than 10
    /// degrees from x is turned onto x.
    pub fn choose(facts: &ShapeFacts, opts: &Options) -> Self {
        let mut why = Vec::new();
        let turn_deg = if facts.alpha_deg.abs() > 10.0 {
            why.push(format!(
                "major axis at {:.1} deg: learned turned by {:.1} deg onto x, so that the principal frame of every grid view stays within (-90, 90] deg (the readings of beta and gamma do not depend on the turn)",
                facts.alpha_deg, -facts.alpha_deg
            ));
            -facts.alpha_deg
        } else {
            0.0
        };
        let r = if facts.centrally_symmetric {
            why.push(format!(
                "centrally symmetric (third-order asymmetry {:.1e}): odd moments from the perspective only, read as pd (scaled to Z_d) with pa20, pa02; no rotation invariant can tell (beta, gamma) from (-beta, -gamma)",
                facts.asymmetry
            ));
            why.push(format!(
                "Z_d only, widened to +-{} deg at 2 deg: a rolled view reads the YX part of its rotation, which tilts further",
                multiple_above(opts.range_deg + 12.0, 2.0)
            ));
            Recipe {
                inputs: Feature::depth_normalized(),
                recentre: true,
                extra_depths_m: vec![opts.depth_m],
                extra_step_deg: 2.0,
                extra_range_deg: multiple_above(opts.range_deg + 12.0, 2.0),
                max_epochs: 200,
                turn_deg,
                why: Vec::new(),
            }
        } else {
            let depths = depth_ladder(opts.depth_range_m.0, opts.depth_range_m.1);
            why.push(format!(
                "no central symmetry (third-order asymmetry {:.3}): the outline's own odd moments pa30..pa03 with pa20, pa02, and the size cue sa",
                facts.asymmetry
            ));
            why.push(format!(
                "trained at the depths {} m too (4 deg grid to +-{} deg): the perspective part of the odd moments grows with the angular size",
                depths.iter().map(|z| format!("{z}")).collect::<Vec<_>>().join(", "),
                multiple_above(opts.range_deg + 8.0, 4.0)
            ));
            let mut inputs = Feature::principal();
            inputs.push(Feature::Sa);
            Recipe {
                inputs,
                recentre: true,
                extra_depths_m: depths,
                extra_step_deg: 4.0,
                extra_range_deg: multiple_above(opts.range_deg + 8.0, 4.0),
                max_epochs: 300,
                turn_deg,
                why: Vec::new(),
            }
        };
        why.push("views re-centred by a virtual rotation, as the estimator reads off-centre views".into());
        Recipe { why, max_epochs: opts.max_epochs.unwrap_or(r.max_epochs), ..r }
    }

    /// The inputs as one comma-separated string.
    pub fn inputs_text(&self) -> String {
        self.inputs.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(",")
    }
}

/// Everything decided before the grid: the outline (turned as the recipe
/// says), its target, facts, verdict and recipe, and the grid's spec.
#[derive(Debug, Clone)]
pub struct Plan {
    pub outline: Outline,
    pub target: Target,
    pub facts: ShapeFacts,
    pub verdict: Verdict,
    pub recipe: Recipe,
    pub spec: GridSpec,
    pub opts: Options,
}

impl Plan {
    /// Stage 1 (module doc). Errors: a bad outline, bad options, an outline
    /// refused ([`Level::Refuse`]) unless `opts.force`.
    pub fn new(outline: Outline, opts: &Options) -> Result<Self, LearnError> {
        check_options(opts)?;
        let cam = opts.camera;
        let target = outline.target()?;
        outline.check_size(&target, &cam, opts.depth_m)?;
        let moments = |source| LearnError::Moments { path: outline.path.clone(), source };
        let facts = ShapeFacts::of(&target, &cam, opts.depth_m).map_err(moments)?;
        let verdict = verdict::of_shape(&facts, outline.other_regions);
        if verdict.level == Level::Refuse && !opts.force {
            return Err(LearnError::Refused { path: outline.path.clone(), verdict });
        }
        let recipe = Recipe::choose(&facts, opts);
        let (outline, target) = if recipe.turn_deg != 0.0 {
            let o = outline.turned(recipe.turn_deg.to_radians());
            let t = o.target()?;
            (o, t)
        } else {
            (outline, target)
        };
        let spec = GridSpec {
            target: outline.name.clone(),
            camera: cam,
            range_deg: opts.range_deg,
            step_deg: opts.step_deg,
            depth_m: opts.depth_m,
            renderer: "exact".into(),
            recentred: recipe.recentre,
            extra_depths_m: recipe.extra_depths_m.clone(),
            extra_step_deg: recipe.extra_step_deg,
            extra_range_deg: recipe.extra_range_deg,
        };
        spec.n_views().map_err(|e| LearnError::Options(e.to_string()))?;
        let plan = Self { outline, target, facts, verdict, recipe, spec, opts: opts.clone() };
        plan.check_views()?;
        Ok(plan)
    }

    /// Every grid view sees the whole outline: checked at the corners and
    /// edge midpoints of each depth's range, where the outline comes nearest
    /// to the image border (the nearest depth first).
    fn check_views(&self) -> Result<(), LearnError> {
        let s = &self.spec;
        let cam = s.camera;
        let mut depths: Vec<(f64, f64)> = vec![(s.depth_m, s.range_deg)];
        depths.extend(s.extra_depths_m.iter().map(|&z| (z, s.extra_range_deg)));
        depths.sort_by(|a, b| a.0.total_cmp(&b.0));
        let outline = self.target.polygon().unwrap_or(&[]);
        for (z, r) in depths {
            for (b, g) in [(-r, -r), (-r, 0.0), (-r, r), (0.0, -r), (0.0, r), (r, -r), (r, 0.0), (r, r)] {
                let pose = grid_pose(Tilt::from_deg(b, g), z);
                let img = project_polygon(&pose, outline).map_err(OutlineError::from)?;
                if let Some(k) = img.iter().position(|q| {
                    let p = cam.to_pixel(*q);
                    !(p.u >= -0.5 && p.u <= cam.width as f64 - 0.5 && p.v >= -0.5 && p.v <= cam.height as f64 - 0.5)
                }) {
                    let k = self.outline.file_index(&self.target, k);
                    return Err(OutlineError::LeavesView {
                        path: self.outline.path.clone(),
                        line: self.outline.lines.get(k).copied().unwrap_or(0),
                        beta_deg: b,
                        gamma_deg: g,
                        depth_m: z,
                    }
                    .into());
                }
            }
        }
        Ok(())
    }

    /// Stage 2: the grid, `tick` once per view; its size is `self.spec.n_views()`.
    pub fn grid(&self, tick: &(dyn Fn() + Sync)) -> Result<Grid, LearnError> {
        Ok(generate(&self.spec, &self.target, &ExactCamera { cam: self.spec.camera }, tick)?)
    }

    /// Stage 3: the separability of the recipe's inputs over the grid's views
    /// at Z_d ([`separability::measure`], pairs at least 5 degrees apart), and
    /// the verdict on it joined to the shape's.
    pub fn check_grid(&self, grid: &Grid) -> Result<(Separability, Verdict), LearnError> {
        let shown = self.grid_name();
        let names: Vec<String> = self.recipe.inputs.iter().map(|f| f.to_string()).collect();
        let pose = grid.select(&["beta_deg".into(), "gamma_deg".into(), "depth_m".into()], &shown)?;
        let k: Vec<usize> = names.iter().map(|n| grid.column_index(n).expect("the grid has every feature")).collect();
        let mut angles = Vec::new();
        let mut x = Vec::new();
        let mut undefined = 0;
        let mut at_zd = 0;
        for (r, row) in grid.rows.iter().enumerate() {
            if pose[r][2] != self.spec.depth_m {
                continue;
            }
            at_zd += 1;
            let v: Vec<f64> = k.iter().map(|&c| row[c]).collect();
            if v.iter().all(|x| x.is_finite()) {
                angles.push((pose[r][0], pose[r][1]));
                x.push(v);
            } else {
                undefined += 1;
            }
        }
        let s = separability::measure(&angles, &x, 5.0);
        let v = verdict::of_grid(&self.verdict, &s, undefined, at_zd, self.facts.centrally_symmetric);
        Ok((s, v))
    }

    /// What the network file calls the grid.
    pub fn grid_name(&self) -> String {
        format!("learn:{}", self.outline.path)
    }

    /// Stage 4: trains on `grid` (rows where an input is undefined, views
    /// where alpha is, are left out), tabulates the reference and stores the
    /// outline. `on_epoch(epoch, validation RMS)` after each epoch.
    pub fn train(&self, grid: &Grid, verdict: &Verdict, on_epoch: &dyn Fn(usize, f64)) -> Result<NetFile, LearnError> {
        let names: Vec<String> = self.recipe.inputs.iter().map(|f| f.to_string()).collect();
        let k: Vec<usize> = names.iter().map(|n| grid.column_index(n).expect("the grid has every feature")).collect();
        let mut kept = grid.clone();
        kept.rows.retain(|r| k.iter().all(|&c| r[c].is_finite()));
        kept.lines.clear();
        let sha = sha256_hex(grid.to_csv().as_bytes());
        let cfg = TrainConfig {
            hidden: self.opts.hidden,
            seed: self.opts.seed,
            max_epochs: self.recipe.max_epochs,
            time_limit_s: self.opts.time_limit_s,
            ..TrainConfig::default()
        };
        let mut by = format!("moment-servo {} learn", env!("CARGO_PKG_VERSION"));
        if verdict.level != Level::Accept {
            by.push_str(&format!(" ({}: {})", verdict.level, verdict.reasons.join("; ")));
        }
        let name = self.grid_name();
        let mut file = fit_grid_with(&kept, &name, &name, &sha, self.recipe.inputs.clone(), &cfg, &by, on_epoch)?;
        file.outline = Some(self.target.polygon().unwrap_or(&[]).iter().map(|p| [p.x, p.y]).collect());
        if self.opts.table_step_deg > 0.0 {
            fit::add_table(&mut file, self.opts.table_step_deg)?;
        }
        Ok(file)
    }

    /// Stage 5: the network's errors on the half-step grid at Z_d (centred,
    /// [`half_step_axis`]), `tick` once per view, and its reading of the
    /// desired view (beta = gamma = 0), degrees.
    pub fn evaluate(&self, file: &NetFile, tick: &(dyn Fn() + Sync)) -> Result<Evaluation, LearnError> {
        let nn = NnTilt::new(file.clone())?;
        let source = ExactCamera { cam: self.spec.camera };
        let axis = half_step_axis(self.spec.range_deg, self.spec.step_deg);
        let at = Placement { x_px: 0.0, y_px: 0.0, depth_m: self.spec.depth_m };
        let points = evaluate(&nn, nn.target(), &source, &axis, at, tick)?;
        let desired = evaluate(&nn, nn.target(), &source, &[0.0], at, &|| {})?;
        Ok(Evaluation { stats: ErrorStats::of(&points), desired: desired[0], points, name: nn.name() })
    }
}

/// The errors of a learned network (stage 5).
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub stats: ErrorStats,
    /// The reading of the desired view.
    pub desired: EvalPoint,
    pub points: Vec<EvalPoint>,
    /// The estimator's name.
    pub name: String,
}

fn check_options(o: &Options) -> Result<(), LearnError> {
    let bad = |m: String| Err(LearnError::Options(m));
    if !(o.depth_m.is_finite() && o.depth_m > 0.0) {
        return bad(format!("the desired depth must be > 0 m, got {}", o.depth_m));
    }
    let (a, b) = o.depth_range_m;
    if !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b) {
        return bad(format!("the depth range must be 0 < min <= max, got {a}..{b}"));
    }
    if !(o.range_deg > 0.0 && o.range_deg <= 60.0) {
        return bad(format!("the grid's range must be in (0, 60] degrees, got {}", o.range_deg));
    }
    if o.hidden == 0 {
        return bad("at least one hidden unit".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn poly(pts: &[[f64; 2]]) -> String {
        pts.iter().map(|p| format!("{} {}\n", p[0], p[1])).collect()
    }

    fn regular(n: usize, r: f64) -> Vec<[f64; 2]> {
        (0..n).map(|k| 2.0 * std::f64::consts::PI * k as f64 / n as f64).map(|t| [r * t.cos(), r * t.sin()]).collect()
    }

    fn verdict_of(pts: &[[f64; 2]]) -> Verdict {
        let o = Outline::parse(&poly(pts), "t.poly", "t").unwrap();
        let t = o.target().unwrap();
        verdict::of_shape(&ShapeFacts::of(&t, &Intrinsics::default(), 0.1).unwrap(), 0)
    }

    #[test]
    fn discs_squares_and_regular_polygons_are_refused() {
        for (what, pts) in [
            ("disc", regular(96, 0.008)),
            ("square", vec![[-0.005, -0.005], [0.005, -0.005], [0.005, 0.005], [-0.005, 0.005]]),
            ("hexagon", regular(6, 0.008)),
            ("triangle", regular(3, 0.008)),
        ] {
            let v = verdict_of(&pts);
            assert_eq!(v.level, Level::Refuse, "{what}: {v}");
            assert!(v.to_string().contains("alpha is undefined") && !v.methods.is_empty(), "{what}: {v}");
        }
        // Nearly isotropic: refused; somewhat elongated: marginal.
        let squash = |k: f64| regular(96, 0.008).into_iter().map(|[x, y]| [x * k, y]).collect::<Vec<_>>();
        // (An ellipse is centrally symmetric: only its elongation counts.)
        assert_eq!(verdict_of(&squash(1.05)).level, Level::Refuse);
        assert_eq!(verdict_of(&squash(1.2)).level, Level::Marginal);
        assert_eq!(verdict_of(&squash(1.5)).level, Level::Accept);
    }

    #[test]
    fn the_star_and_the_whale_are_accepted_with_their_recipes() {
        let opts = Options::default();
        for name in ["star", "whale"] {
            let o = Outline::read(name, None).unwrap();
            let t = o.target().unwrap();
            let f = ShapeFacts::of(&t, &opts.camera, 0.1).unwrap();
            assert_eq!(verdict::of_shape(&f, 0).level, Level::Accept, "{name}");
            let r = Recipe::choose(&f, &opts);
            assert_eq!(r.turn_deg, 0.0, "{name}");
            if name == "star" {
                assert!(f.centrally_symmetric);
                assert_eq!(r.inputs, Feature::depth_normalized());
                assert_eq!((r.extra_depths_m.clone(), r.extra_step_deg, r.extra_range_deg, r.max_epochs), (vec![0.1], 2.0, 52.0, 200));
            } else {
                assert!(!f.centrally_symmetric);
                assert_eq!(r.inputs_text(), "pa20,pa02,pa30,pa21,pa12,pa03,sa");
                assert_eq!(
                    (r.extra_depths_m.clone(), r.extra_step_deg, r.extra_range_deg, r.max_epochs),
                    (vec![0.1, 0.15, 0.2, 0.3, 0.45, 0.6], 4.0, 48.0, 300)
                );
            }
        }
    }

    #[test]
    fn depth_ladder_is_the_whales() {
        assert_eq!(depth_ladder(0.1, 0.6), vec![0.1, 0.15, 0.2, 0.3, 0.45, 0.6]);
        assert_eq!(depth_ladder(0.2, 0.5), vec![0.2, 0.3, 0.4, 0.5]);
        assert_eq!(depth_ladder(0.3, 0.3), vec![0.3]);
    }

    #[test]
    fn bad_outlines_name_the_file_and_line() {
        let e = |text: &str| Outline::parse(text, "o.poly", "o").unwrap_err().to_string();
        let msg = e("# two\n0 0\n0.01 0\n");
        assert_eq!(msg, "o.poly: 2 vertices; an outline needs at least 3");
        let msg = e("0 0\n0.01 0.01\n0.01 0\n0 0.01\n");
        assert!(msg.starts_with("o.poly:1: the edge from line 1 to line 2 crosses the edge from line 3 to line 4"), "{msg}");
        let msg = e("0 0\n0.01 0\n0.01 0\n0 0.01\n");
        assert!(msg.starts_with("o.poly:3: the vertex repeats the one of line 2"), "{msg}");
        // An open arc: the closing edge is far longer than the others.
        let arc: Vec<[f64; 2]> = (0..12).map(|k| k as f64 * 0.25).map(|t| [0.01 * t.cos(), 0.01 * t.sin()]).collect();
        let msg = e(&poly(&arc));
        assert!(msg.starts_with("o.poly:12: the outline is not closed") && msg.contains("line 1"), "{msg}");
        // A closed file (last vertex = first) is fine.
        let mut closed = regular(8, 0.01).into_iter().map(|[x, y]| [1.5 * x, y]).collect::<Vec<_>>();
        closed.push(closed[0]);
        assert_eq!(Outline::parse(&poly(&closed), "c.poly", "c").unwrap().points.len(), 8);
        // The whale in millimetres: too large for the image at Z_d.
        let whale = crate::shipped::file("scenes/targets/whale.poly").unwrap();
        let mm: String = whale
            .lines()
            .map(|l| {
                if l.starts_with('#') {
                    format!("{l}\n")
                } else {
                    let v: Vec<f64> = l.split_whitespace().map(|t| t.parse::<f64>().unwrap() * 1000.0).collect();
                    format!("{} {}\n", v[0], v[1])
                }
            })
            .collect();
        let o = Outline::parse(&mm, "whale_mm.poly", "whale_mm").unwrap();
        let msg = Plan::new(o, &Options::default()).unwrap_err().to_string();
        assert!(msg.starts_with("whale_mm.poly:") && msg.contains("outside the image") && msg.contains("millimetres"), "{msg}");
        let line: usize = msg["whale_mm.poly:".len()..].split(':').next().unwrap().parse().unwrap();
        assert!(line > 2, "{msg}");
        // A speck: too small.
        let o = Outline::parse(&poly(&[[0.0, 0.0], [1e-4, 0.0], [0.0, 5e-5]]), "speck.poly", "speck").unwrap();
        let msg = Plan::new(o, &Options::default()).unwrap_err().to_string();
        assert!(msg.contains("too small") && msg.starts_with("speck.poly"), "{msg}");
    }

    #[test]
    fn a_refused_outline_makes_no_plan() {
        let o = Outline::parse(&poly(&regular(5, 0.01)), "pentagon.poly", "pentagon").unwrap();
        let e = Plan::new(o, &Options::default()).unwrap_err();
        assert!(matches!(e, LearnError::Refused { .. }), "{e}");
        assert!(e.to_string().starts_with("pentagon.poly: refused: its second moments are isotropic"), "{e}");
    }

    /// A coarse grid and a short training, end to end: the file carries the
    /// outline, so its estimator needs no target file, and reads the desired
    /// view near (0, 0).
    #[test]
    fn a_coarse_learn_gives_a_self_contained_network() {
        let text = poly(&[[-0.012, -0.004], [0.01, -0.005], [0.014, 0.0], [0.006, 0.006], [-0.004, 0.003], [-0.013, 0.005]]);
        let o = Outline::parse(&text, "mem/blob.poly", "blob").unwrap();
        let opts =
            Options { range_deg: 10.0, step_deg: 2.0, depth_range_m: (0.1, 0.2), hidden: 6, max_epochs: Some(40), ..Options::default() };
        let plan = Plan::new(o, &opts).unwrap();
        let grid = plan.grid(&|| {}).unwrap();
        let (_, v) = plan.check_grid(&grid).unwrap();
        assert_ne!(v.level, Level::Refuse, "{v}");
        let file = plan.train(&grid, &v, &|_, _| {}).unwrap();
        let back = NetFile::from_json(&file.to_json(), "mem").unwrap();
        assert!(back.outline.is_some() && back.reference.is_some());
        let nn = NnTilt::new(back).unwrap();
        assert_eq!(nn.target().name, "blob");
        let e = plan.evaluate(&file, &|| {}).unwrap();
        assert_eq!(e.stats.n, 100);
        assert!(e.stats.rms_beta_deg < 2.0 && e.stats.rms_gamma_deg < 2.0, "{:?}", e.stats);
        assert!(e.desired.beta_hat_deg.abs() < 1.0 && e.desired.gamma_hat_deg.abs() < 1.0, "{:?}", e.desired);
    }
}
