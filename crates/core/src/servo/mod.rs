//! The closed loop: image -> moments -> tilt and plane estimates -> features
//! and interaction matrix -> law -> camera twist -> plant, every period, with
//! a log row per step and one named reason at the end.

pub mod log;
pub mod method;
pub mod plant;

pub use method::{AlphaRange, DepthSource, Method, PRESETS, Preset, TiltSource, UnknownMethod};

pub use plant::{FreeCamera, Plant, PlantError, joint_velocity_for};

use crate::camera::Intrinsics;
use crate::control::tahri::{self, InvariantPair};
use crate::control::{Conditioning, ControlError, Law, condition_number, paper_features, paper_interaction, scaled_condition_number, slot};
use crate::estimator::Tilt;
pub use crate::estimator::TiltEstimator;
use crate::estimator::View;
use crate::estimator::depth::{depth_from_area, plane_paper};
use crate::estimator::pose::tilt_of_pose;
use crate::moments::{CentralMoments, FullTurnReference};
use crate::plane::Plane;
use crate::source::{MomentSource, SourceError};
use crate::target::{Target, view_margin_px};
use nalgebra::{Isometry3, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// Thresholds that end a run. These are the loop's only stop rules, and
/// every method runs under the same ones. Each step, in this order:
///
/// 1. the image is read and the features measured; a step without features
///    ends the run (`left_field_of_view` when the outline is within
///    `border_margin_px` of the border or no image of it is usable,
///    `estimator_failure`, `control_failure`, `bad_image`);
/// 2. **convergence first**: every component of e = s - s*, in units of its
///    tolerance ([`Servo::tolerances`]), below 1 for `settle_steps`
///    consecutive steps ends the run `converged`, whatever else this step
///    would stop for;
/// 3. `left_field_of_view`: the outline within `border_margin_px` of the
///    border;
/// 4. `ill_conditioned`: the law refuses J when the condition number of J with
///    each row divided by its feature's tolerance exceeds
///    [`Law::max_condition`] (judged without units:
///    [`crate::control::scaled_condition_number`]);
/// 5. `diverged`: the scaled error beyond `divergence_factor` times its start;
/// 6. `latency_bound`: on a plant with a real clock ([`Plant::clock_s`]),
///    the step's frame older than `max_latency_s` when its command would
///    leave: the command is not sent (a law acting on so old an image would
///    move the arm on a view it no longer has);
/// 7. `timeout` after `timeout_s` (simulated time, or the real plant's
///    clock); then the plant moves (`joint_limit`,
///    `collision` when the simulated arm touches the table or the card,
///    `plant_failure`).
///
/// How a sweep scores a run is not the loop's business: a run that ends, for
/// whatever reason, within the success bound of the desired pose is a
/// success (`moment_servo_workbench::sweep::run_one`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopRules {
    /// Converged when |x_g - x_g*|, |y_g - y_g*| (pixels) ...
    pub tol_centroid_px: f64,
    /// ... |a - a*| / a* ...
    pub tol_area_rel: f64,
    /// ... alpha (degrees) ...
    pub tol_angle_deg: f64,
    /// ... and the tilt features m_x, m_y (degrees: they are estimates, and a
    /// network fed with rendered images reads them to a few hundredths of a
    /// degree, so they get their own, looser tolerance) stay below these ...
    pub tol_tilt_deg: f64,
    /// ... for this many consecutive steps.
    pub settle_steps: usize,
    /// Failure: the target comes closer than this to the image border, pixels.
    pub border_margin_px: f64,
    /// Failure: the scaled feature error grows beyond this factor of its start.
    pub divergence_factor: f64,
    /// Failure: no convergence within this simulated time, seconds.
    pub timeout_s: f64,
    /// Safe stop: the frame of a step older than this when its command would
    /// leave (capture to command), seconds; `None`: no bound. Judged on
    /// plants with a real clock only (a simulated frame is never old).
    pub max_latency_s: Option<f64>,
}

impl Default for StopRules {
    fn default() -> Self {
        Self {
            tol_centroid_px: 0.05,
            tol_area_rel: 2e-4,
            tol_angle_deg: 0.01,
            tol_tilt_deg: 0.1,
            settle_steps: 3,
            border_margin_px: 1.0,
            divergence_factor: 10.0,
            timeout_s: 40.0,
            max_latency_s: None,
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Converged,
    LeftFieldOfView,
    JointLimit,
    IllConditioned,
    Diverged,
    Timeout,
    /// The tilt estimator gave no estimate (a network that refuses the view, a
    /// non-finite tilt, no tilt-corrected depth).
    EstimatorFailure,
    /// The image gave non-finite moments (a broken camera or renderer).
    BadImage,
    /// The image pipeline lost the tracked target.
    LostTarget,
    /// The simulated arm touched the table or the target card.
    Collision,
    PlantFailure,
    /// A safe stop on a real clock: a step's frame was older than
    /// [`StopRules::max_latency_s`] when its command would have left, so
    /// the command was not sent.
    LatencyBound,
    /// The features or the law could not be computed from the image's
    /// moments: an undefined orientation, a feature or an interaction matrix
    /// that is not finite ([`ControlError`]; an ill-conditioned J is
    /// `ill_conditioned`).
    ControlFailure,
}

/// The summary name ([`StopReason::name`]): `converged`, `left_field_of_view`.
impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl StopReason {
    pub fn is_success(self) -> bool {
        self == StopReason::Converged
    }

    /// The name in summary.json and the sweeps' CSV (`left_field_of_view`).
    pub fn name(self) -> String {
        serde_json::to_value(self).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
    }
}

/// Everything the loop needs besides the plant, the image source and the estimator.
#[derive(Debug, Clone)]
pub struct ServoConfig {
    pub method: Method,
    pub law: Law,
    pub period_s: f64,
    /// Desired depth Z_d of the target (fronto-parallel, centred), metres.
    pub z_d: f64,
    /// c_x, c_y of m_x = c_x beta, m_y = c_y gamma.
    pub cx: f64,
    pub cy: f64,
    /// The invariants of the tahri2005 features.
    pub tahri_pair: InvariantPair,
    pub stop: StopRules,
}

impl ServoConfig {
    /// The paper's loop for `method` on `target`: gain
    /// `gain`, period `period_s`, desired depth `z_d`, c_x = c_y = 1, the
    /// paper's invariants for the target ([`InvariantPair::for_target`]) and
    /// the default stop rules. The law inverts J as the method's authors
    /// do ([`Method::inverse`]).
    pub fn new(method: Method, gain: f64, period_s: f64, z_d: f64, target: &Target) -> Self {
        Self {
            method,
            law: Law { gain, inverse: method.inverse(), ..Law::default() },
            period_s,
            z_d,
            cx: 1.0,
            cy: 1.0,
            tahri_pair: InvariantPair::for_target(target),
            stop: StopRules::default(),
        }
    }
}

/// One control step, as logged.
#[derive(Debug, Clone)]
pub struct Step {
    pub t_s: f64,
    pub s: Vector6<f64>,
    pub s_star: Vector6<f64>,
    pub e: Vector6<f64>,
    pub u: Vector6<f64>,
    pub joints: Option<(Vec<f64>, Vec<f64>)>,
    pub b_t_c: Isometry3<f64>,
    pub beta_true: f64,
    pub gamma_true: f64,
    pub beta_est: f64,
    pub gamma_est: f64,
    pub z_true: f64,
    pub z_est: f64,
    pub plane_true: Plane,
    pub plane_est: Plane,
    /// cond(J) in raw units.
    pub cond: f64,
    /// cond(J) with each row in units of its feature's tolerance (the stop rule).
    pub cond_scaled: f64,
    pub border_px: f64,
    /// The arm's clearance to the table and the card, metres
    /// ([`Plant::clearance_m`]); NaN when the plant does not know it.
    pub clearance_m: f64,
    /// The step's duration on the loop's clock: t_k - t_(k-1), seconds (0 at
    /// the first step): the period in simulation, the real time on a plant
    /// with a clock.
    pub step_s: f64,
    /// The age of the step's frame when its command left: t_sent -
    /// t_capture, seconds, on the host's clock; at a step that sends no
    /// command, its age when the loop stopped. 0 in simulation and for a
    /// source that images a pose when asked ([`MomentSource::capture_time`]).
    pub latency_s: f64,
    /// The step's command left after its deadline (the end of its period):
    /// the step took longer than the period ([`Plant::last_command`]).
    pub deadline_missed: bool,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub reason: StopReason,
    pub detail: String,
    pub steps: usize,
    pub t_s: f64,
}

/// The truth about the current view: tilt of cd_R_c = c_R_o^T (the target is
/// fronto-parallel in the desired frame), the plane, the centroid depth.
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    pub beta: f64,
    pub gamma: f64,
    pub plane: Plane,
    /// Depth of the target's origin (its centroid), metres.
    pub z: f64,
}

impl Truth {
    pub fn of(c_t_o: &Isometry3<f64>) -> Self {
        let Tilt { beta, gamma } = tilt_of_pose(c_t_o).0;
        let n = c_t_o.rotation * Vector3::z();
        let d = n.dot(&c_t_o.translation.vector);
        let (n, d) = if d < 0.0 { (-n, -d) } else { (n, d) };
        Self { beta, gamma, plane: Plane::new(n.x / d, n.y / d, n.z / d), z: c_t_o.translation.z }
    }
}

/// Smallest distance, in pixels, from the projected outline to the image
/// border (negative once a vertex is outside); -inf when behind the camera,
/// or when the camera is behind the target's plane (n·t <= 0 with n the
/// target's normal and t its origin in the camera frame: a card seen from its
/// back shows no outline; a free camera can jump there in one step of an
/// unsaturated law, and the mirrored view has the same invariants).
pub fn border_distance_px(target: &Target, cam: &Intrinsics, c_t_o: &Isometry3<f64>) -> f64 {
    let n = c_t_o.rotation * Vector3::z();
    if !(n.dot(&c_t_o.translation.vector) > 0.0) {
        return f64::NEG_INFINITY;
    }
    view_margin_px(target, cam, c_t_o).map_or(f64::NEG_INFINITY, |(m, _)| m)
}

/// Depth of the target's centre and distance of its plane from the area and
/// the tilt: (Z_g, d).
///
/// A plane element dA at X, on the plane n·X = d, images to the normalized
/// area dA (n·X) / Z^3 = dA d / Z^3; for the whole target, to first order in
/// its size, a = A_o d / Z_g^3 with d = Z_g n·g, g = (x_g, y_g, 1). At the
/// desired view (fronto-parallel, centred at Z_d) a* = A_o / Z_d^2, so
///
/// Z_g = Z_d sqrt(a* n·g / a),  d = Z_g n·g,
///
/// n = (-sin gamma, sin beta cos gamma, cos beta cos gamma) from the tilt.
/// Without the tilt (n·g = 1) it is the paper's eq. 23 corrected
/// (docs/explanation/paper.md, "Eq. 23 is inverted"), which the `nn` method uses as d; on the grid (centred, n·g =
/// cos beta cos gamma) it is the grid's area-ratio correction with the
/// affine ratio ([`crate::estimator::depth::depth_from_area_tilted`]).
pub fn tilt_corrected_depth(beta: f64, gamma: f64, mu: &CentralMoments, a_star: f64, z_d: f64) -> (f64, f64) {
    let n = Vector3::new(-gamma.sin(), beta.sin() * gamma.cos(), beta.cos() * gamma.cos());
    let ng = n.dot(&Vector3::new(mu.xg(), mu.yg(), 1.0));
    let z = z_d * (a_star * ng / mu.area()).sqrt();
    (z, z * ng)
}

/// Wraps an orientation difference to (-pi/2, pi/2]: alpha is defined modulo pi.
fn wrap_half_pi(a: f64) -> f64 {
    let p = std::f64::consts::PI;
    let mut x = a % p;
    if x > p / 2.0 {
        x -= p;
    } else if x <= -p / 2.0 {
        x += p;
    }
    x
}

/// Wraps an orientation difference to (-pi, pi].
fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let x = a.rem_euclid(t);
    if x > t / 2.0 { x - t } else { x }
}

/// The features of the current view for a method: s, J, the tilt and plane used.
struct Measurement {
    s: Vector6<f64>,
    j: nalgebra::Matrix6<f64>,
    beta: f64,
    gamma: f64,
    plane: Plane,
    z_est: f64,
}

/// The closed loop over one plant.
pub struct Servo<'a> {
    pub config: ServoConfig,
    pub target: &'a Target,
    pub source: &'a dyn MomentSource,
    pub estimator: Option<&'a dyn TiltEstimator>,
    /// Area a*, features s* and interaction matrix L* of the desired view.
    a_star: f64,
    s_star: Vector6<f64>,
    j_star: nalgebra::Matrix6<f64>,
    /// The reference of the full-turn alpha, for the methods that use it on
    /// a target without central symmetry.
    full_turn: Option<FullTurnReference>,
}

/// Order of the moments the loop computes (the invariants' rows need 6).
const ORDER: usize = 6;

impl<'a> Servo<'a> {
    /// Prepares a run: renders the desired view (target fronto-parallel at
    /// c_T_o* = `cd_t_o`) to get s*.
    pub fn new(
        config: ServoConfig,
        target: &'a Target,
        source: &'a dyn MomentSource,
        estimator: Option<&'a dyn TiltEstimator>,
        cd_t_o: &Isometry3<f64>,
    ) -> Result<Self, ServoError> {
        if config.method.needs_estimator() && estimator.is_none() {
            return Err(ServoError::NoEstimator(config.method.name()));
        }
        let order = estimator.map_or(ORDER, |e| e.moment_order().max(ORDER));
        let mu = CentralMoments::from_raw(&source.moments(target, cd_t_o, order)?).map_err(SourceError::from)?;
        let full_turn = if config.method.full_turn_alpha() && !target.is_centrally_symmetric() {
            Some(mu.full_turn_reference().map_err(|e| ServoError::Desired(e.to_string()))?)
        } else {
            None
        };
        let mut me = Self {
            config,
            target,
            source,
            estimator,
            a_star: mu.area(),
            s_star: Vector6::zeros(),
            j_star: nalgebra::Matrix6::zeros(),
            full_turn,
        };
        let truth = Truth::of(cd_t_o);
        let m = me.measure(&mu, &truth, cd_t_o).map_err(|e| ServoError::Desired(e.to_string()))?;
        // At the desired pose m_x* = m_y* = 0 by definition, whatever the estimator says.
        me.s_star = m.s;
        me.j_star = m.j;
        if me.config.method.tahri().is_none() {
            me.s_star[slot::M_X] = 0.0;
            me.s_star[slot::M_Y] = 0.0;
        }
        Ok(me)
    }

    /// Replaces s* and a* with the features a camera measured at the desired
    /// view (a taught cell): m_x* = c_x beta*, m_y* = c_y gamma* as the
    /// estimator reads that view, so that the error of the law u = -K J^-1 (s - s*) (eq. 29) vanishes where
    /// the camera saw the taught frames, and Z = Z_d sqrt(a* / a) (eq. 23
    /// corrected) is measured against the taught area.
    pub fn set_desired(&mut self, s_star: Vector6<f64>, a_star: f64) {
        self.s_star = s_star;
        self.a_star = a_star;
    }

    /// The desired features s*.
    pub fn s_star(&self) -> Vector6<f64> {
        self.s_star
    }

    /// The interaction matrix L* of the desired view (the desired plane there
    /// is the true one).
    pub fn j_star(&self) -> nalgebra::Matrix6<f64> {
        self.j_star
    }

    fn measure(&self, mu: &CentralMoments, truth: &Truth, c_t_o: &Isometry3<f64>) -> Result<Measurement, StepFailure> {
        let cfg = &self.config;
        // Depth from the area, the paper's eq. 23 corrected (docs/explanation/paper.md, "Eq. 23 is inverted"):
        // area scales as 1/Z^2, so Z_i = Z_d sqrt(a* / a).
        let z_area = depth_from_area(mu.area(), self.a_star, cfg.z_d);
        let est = |mu: &CentralMoments| -> Result<(f64, f64), StepFailure> {
            let e = self.estimator.ok_or(StepFailure::Estimator("no estimator".into()))?;
            let view = View { mu, c_t_o: Some(c_t_o) };
            // The estimator reads rolled, off-centre views (estimator::nn).
            let t = e.estimate(&view).map_err(|err| StepFailure::Estimator(err.to_string()))?;
            let (b, g) = (t.beta, t.gamma);
            if !(b.is_finite() && g.is_finite()) {
                return Err(StepFailure::Estimator("non-finite tilt estimate".into()));
            }
            Ok((b, g))
        };
        let (beta, gamma, plane, z_est) = match cfg.method {
            Method::Features { tilt, depth, .. } => {
                let (b, g) = match tilt {
                    TiltSource::Estimator => est(mu)?,
                    TiltSource::Truth => (truth.beta, truth.gamma),
                };
                match depth {
                    DepthSource::Area => (b, g, plane_paper(Tilt::new(b, g), z_area), z_area),
                    DepthSource::AreaTiltCorrected => {
                        let (z, d) = tilt_corrected_depth(b, g, mu, self.a_star, cfg.z_d);
                        if !(z.is_finite() && z > 0.0) {
                            return Err(StepFailure::Estimator(format!(
                                "no tilt-corrected depth: the plane of the estimated tilt (beta {:.1} deg, gamma {:.1} deg) does not face the centroid's ray",
                                b.to_degrees(),
                                g.to_degrees()
                            )));
                        }
                        (b, g, plane_paper(Tilt::new(b, g), d), z)
                    }
                    DepthSource::Constant => (b, g, Plane::fronto_parallel(cfg.z_d), cfg.z_d),
                    DepthSource::Truth => (b, g, truth.plane, 1.0 / truth.plane.inverse_depth(mu.xg(), mu.yg())),
                }
            }
            Method::Tahri(v) => match v.plane {
                tahri::PlaneChoice::True => (f64::NAN, f64::NAN, truth.plane, 1.0 / truth.plane.inverse_depth(mu.xg(), mu.yg())),
                tahri::PlaneChoice::Desired => (f64::NAN, f64::NAN, Plane::fronto_parallel(cfg.z_d), cfg.z_d),
            },
        };
        let (mut s, j) = if let Some(v) = cfg.method.tahri() {
            let pair = v.pair(cfg.tahri_pair);
            (tahri::features(mu, pair, self.a_star, cfg.z_d)?, tahri::interaction(mu, &plane, pair, self.a_star, cfg.z_d)?)
        } else {
            (paper_features(mu, beta, gamma, cfg.cx, cfg.cy)?, paper_interaction(mu, &plane, beta, gamma, cfg.cx, cfg.cy)?)
        };
        if let Some(r) = &self.full_turn {
            s[slot::ALPHA] = mu.alpha_full_turn(r).map_err(ControlError::from)?;
        }
        Ok(Measurement { s, j, beta, gamma, plane, z_est })
    }

    /// e = s - s*, with the orientation wrapped: to (-pi/2, pi/2] where alpha
    /// is defined modulo pi, to (-pi, pi] where it runs over a full turn.
    fn error(&self, s: &Vector6<f64>) -> Vector6<f64> {
        let mut e = s - self.s_star;
        e[slot::ALPHA] = if self.full_turn.is_some() { wrap_pi(e[slot::ALPHA]) } else { wrap_half_pi(e[slot::ALPHA]) };
        e
    }

    /// The matrix the law inverts: the current one, or for the baseline's
    /// variants L* or (L + L*)/2 ([`tahri::Variant::combine`]).
    fn law_matrix(&self, j: &nalgebra::Matrix6<f64>) -> nalgebra::Matrix6<f64> {
        self.config.method.tahri().map_or(*j, |v| v.combine(j, &self.j_star))
    }

    /// Each error component in units of its convergence tolerance: e_k / tol_k.
    pub fn scaled(&self, e: &Vector6<f64>) -> Vector6<f64> {
        e.component_div(&self.tolerances())
    }

    /// The convergence tolerance of each feature, in the units of e: the
    /// centroid's `tol_centroid_px` over p_x, the area's `tol_area_rel` a*,
    /// the tilt features' `tol_tilt_deg`, alpha's `tol_angle_deg`; for the
    /// baseline, the same for x_n = a_n x_g and a_n (a_n ~ Z*, da_n/a_n =
    /// -da/(2a)) and 1e-4 for each invariant.
    pub fn tolerances(&self) -> Vector6<f64> {
        let cam = self.source.intrinsics();
        let st = &self.config.stop;
        let ang = st.tol_angle_deg.to_radians();
        let tahri = self.config.method.tahri().is_some();
        let (xy, a) = if tahri {
            // x_n = a_n x_g with a_n ~ Z*: the centroid tolerance scaled alike.
            let an = self.config.z_d;
            (st.tol_centroid_px / cam.px * an, st.tol_area_rel * an / 2.0)
        } else {
            (st.tol_centroid_px / cam.px, st.tol_area_rel * self.a_star)
        };
        let tilt = st.tol_tilt_deg.to_radians();
        let t = if tahri { 1e-4 } else { tilt };
        Vector6::new(xy, xy, a, t, t, ang)
    }

    /// Runs to the end, calling `on_step` after every logged step (it may
    /// write the log incrementally). The plant is always commanded to stop.
    pub fn run(&self, plant: &mut dyn Plant, mut on_step: impl FnMut(&Step)) -> Outcome {
        let out = self.run_inner(plant, &mut on_step);
        plant.stop();
        out
    }

    fn run_inner(&self, plant: &mut dyn Plant, on_step: &mut dyn FnMut(&Step)) -> Outcome {
        let cfg = &self.config;
        let cam = *self.source.intrinsics();
        let max_steps = (cfg.stop.timeout_s / cfg.period_s).ceil() as usize;
        let mut settled = 0;
        let mut e_prev: Option<Vector6<f64>> = None;
        let mut start_norm = None;
        // The loop's clock: the plant's own where it has one (a real arm),
        // else the count of periods (simulated time).
        let clock0 = plant.clock_s();
        let clock = |plant: &dyn Plant, k: usize| match (clock0, plant.clock_s()) {
            (Some(c0), Some(c)) => c - c0,
            _ => k as f64 * cfg.period_s,
        };
        let mut t_prev: Option<f64> = None;
        let end = |reason, detail: String, k: usize, t_s: f64| Outcome { reason, detail, steps: k, t_s };
        for k in 0..=max_steps {
            let t_s = clock(plant, k);
            let end = |reason, detail: String, k: usize| end(reason, detail, k, t_s);
            let c_t_o = plant.c_t_o();
            let truth = Truth::of(&c_t_o);
            let order = self.estimator.map_or(ORDER, |e| e.moment_order().max(ORDER));
            let m = self.source.moments(self.target, &c_t_o, order);
            // A source of real images measures the border on the image; for
            // one that images a pose, the outline is projected.
            let border = self.source.image_border_px().unwrap_or_else(|| border_distance_px(self.target, &cam, &c_t_o));
            let left = border < cfg.stop.border_margin_px;
            let left_msg = || format!("the target is {border:.1} px from the image border");
            // 1. The features (StopRules' doc gives the order of the rules).
            let m = match m {
                Ok(m) => m,
                Err(_) if left => return end(StopReason::LeftFieldOfView, left_msg(), k),
                Err(e @ SourceError::Frame(_)) => return end(StopReason::BadImage, format!("no frame: {e}"), k),
                Err(SourceError::LostTarget(e)) => return end(StopReason::LostTarget, e, k),
                Err(e) => return end(StopReason::LeftFieldOfView, format!("no usable image: {e}"), k),
            };
            if !m.data().iter().all(|v| v.is_finite()) {
                if left {
                    return end(StopReason::LeftFieldOfView, left_msg(), k);
                }
                return end(StopReason::BadImage, "the image's moments are not finite".into(), k);
            }
            let mu = match CentralMoments::from_raw(&m) {
                Ok(mu) => mu,
                Err(_) if left => return end(StopReason::LeftFieldOfView, left_msg(), k),
                Err(e) => return end(StopReason::LeftFieldOfView, format!("no usable image: {e}"), k),
            };
            let m = match self.measure(&mu, &truth, &c_t_o) {
                Ok(m) => m,
                Err(_) if left => return end(StopReason::LeftFieldOfView, left_msg(), k),
                Err(StepFailure::Estimator(s)) => return end(StopReason::EstimatorFailure, s, k),
                Err(StepFailure::Control(e)) => return end(StopReason::ControlFailure, e.to_string(), k),
            };
            let e = self.error(&m.s);
            let tol = self.tolerances();
            let scaled = e.component_div(&tol);
            let norm = scaled.norm();
            let start = *start_norm.get_or_insert(norm);
            let j = self.law_matrix(&m.j);
            // The law's time step: the real one on a plant with a clock.
            let step_s = t_prev.map_or(0.0, |t| if clock0.is_some() { t_s - t } else { cfg.period_s });
            let dt_law = if clock0.is_some() && step_s > 0.0 { step_s } else { cfg.period_s };
            let law = cfg.law.twist(&j, &e, e_prev.as_ref(), dt_law, &tol);
            let (u, cond) = match &law {
                Ok((u, c)) => (*u, *c),
                Err(_) => (Vector6::zeros(), Conditioning { raw: condition_number(&j), scaled: scaled_condition_number(&j, &tol) }),
            };
            let mut step = Step {
                t_s,
                s: m.s,
                s_star: self.s_star,
                e,
                u,
                joints: plant.joints(),
                b_t_c: plant.b_t_c(),
                beta_true: truth.beta,
                gamma_true: truth.gamma,
                beta_est: m.beta,
                gamma_est: m.gamma,
                z_true: truth.z,
                z_est: m.z_est,
                plane_true: truth.plane,
                plane_est: m.plane,
                cond: cond.raw,
                cond_scaled: cond.scaled,
                border_px: border,
                clearance_m: plant.clearance_m().unwrap_or(f64::NAN),
                step_s,
                latency_s: 0.0,
                deadline_missed: false,
            };
            t_prev = Some(t_s);
            // The frame's age at `at`, on the host's clock (0 for a source
            // that images a pose when asked).
            let captured = self.source.capture_time();
            let age = |at: std::time::Instant| captured.map_or(0.0, |c| at.saturating_duration_since(c).as_secs_f64());
            // 2. Convergence before any other stop of the same step; 3.-5.
            settled = if scaled.amax() < 1.0 { settled + 1 } else { 0 };
            let stop = if settled >= cfg.stop.settle_steps {
                Some((StopReason::Converged, format!("all features within tolerance for {settled} steps")))
            } else if left {
                Some((StopReason::LeftFieldOfView, left_msg()))
            } else if let Err(err) = &law {
                Some(match err {
                    ControlError::IllConditioned { cond, max } => {
                        (StopReason::IllConditioned, format!("cond(J scaled by the tolerances) = {cond:.3e} > {max:.1e}"))
                    }
                    err => (StopReason::ControlFailure, err.to_string()),
                })
            } else if norm > cfg.stop.divergence_factor * start.max(1.0) {
                Some((StopReason::Diverged, format!("scaled error {norm:.3e} > {} x its start", cfg.stop.divergence_factor)))
            } else {
                None
            };
            let stop = stop.or_else(|| {
                // 6. The frame's age, judged before the command leaves.
                let bound = cfg.stop.max_latency_s.filter(|_| clock0.is_some())?;
                let a = age(std::time::Instant::now());
                (a > bound).then(|| {
                    (StopReason::LatencyBound, format!("the frame was {:.1} ms old, beyond the bound of {:.1} ms", a * 1e3, bound * 1e3))
                })
            });
            // 7. The timeout: on the plant's clock where it has one.
            let timed_out = k == max_steps || (clock0.is_some() && t_s >= cfg.stop.timeout_s);
            let stop = match stop {
                Some(s) => Some(s),
                None if timed_out => Some((StopReason::Timeout, format!("not converged within {} s", cfg.stop.timeout_s))),
                None => match plant.apply(&u, cfg.period_s) {
                    Ok(()) => None,
                    Err(err) => {
                        let reason = match err {
                            PlantError::JointLimit { .. } => StopReason::JointLimit,
                            PlantError::Singular { .. } => StopReason::IllConditioned,
                            PlantError::Collision { .. } => StopReason::Collision,
                            PlantError::Other(_) => StopReason::PlantFailure,
                        };
                        Some((reason, err.to_string()))
                    }
                },
            };
            // The step is logged once its command has left (or the run stops).
            match (&stop, plant.last_command()) {
                (None, Some(sent)) => {
                    step.latency_s = age(sent.sent);
                    step.deadline_missed = sent.deadline_missed;
                }
                _ if clock0.is_some() => step.latency_s = age(std::time::Instant::now()),
                _ => {}
            }
            on_step(&step);
            if let Some((reason, detail)) = stop {
                // A timeout in simulated time counts the periods the run was given.
                let k = if reason == StopReason::Timeout && clock0.is_none() { max_steps } else { k };
                return end(reason, detail, k);
            }
            e_prev = Some(e);
        }
        end(StopReason::Timeout, format!("not converged within {} s", cfg.stop.timeout_s), max_steps, max_steps as f64 * cfg.period_s)
    }
}

/// A step that could not produce features.
#[derive(Debug)]
enum StepFailure {
    Estimator(String),
    Control(ControlError),
}

impl From<ControlError> for StepFailure {
    fn from(e: ControlError) -> Self {
        StepFailure::Control(e)
    }
}

impl std::fmt::Display for StepFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepFailure::Estimator(s) => write!(f, "estimator: {s}"),
            StepFailure::Control(e) => write!(f, "{e}"),
        }
    }
}

/// Errors before a run starts.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    #[error("method {0} needs a tilt estimator (a network file)")]
    NoEstimator(&'static str),
    #[error("the desired view: {0}")]
    Render(#[from] SourceError),
    #[error("the desired view gives no features: {0}")]
    Desired(String),
}

#[cfg(test)]
mod tests {
    use super::StopReason;

    /// A stop reason shows its summary name, the one summary.json and runs.csv write.
    #[test]
    fn a_stop_reason_displays_its_summary_name() {
        for (r, name) in [
            (StopReason::Converged, "converged"),
            (StopReason::LeftFieldOfView, "left_field_of_view"),
            (StopReason::EstimatorFailure, "estimator_failure"),
            (StopReason::ControlFailure, "control_failure"),
            (StopReason::LatencyBound, "latency_bound"),
        ] {
            assert_eq!(r.to_string(), name);
            assert_eq!(r.name(), name);
            assert_eq!(serde_json::from_value::<StopReason>(serde_json::Value::String(name.into())).unwrap(), r);
        }
    }
}
