//! `grid --backend hardware`: the training grid taken on the arm, as the
//! paper took it (Section 6: the object imaged at each (beta, gamma) of the
//! grid, the desired features at beta = gamma = 0).
//!
//! At each node the camera is placed where the rendered grid puts it: the
//! object centred on the optical axis at Z_d, and the camera turned through
//! cd_R_c = Ry(gamma) Rx(beta) about the object's centre, c_T_o = (cd_R_c^T,
//! (0, 0, Z_d)). With the taught object pose cd_T_o (fronto-parallel at Z_d,
//! its centroid where the outline's lies) and the taught camera b_T_cd =
//! FK(q_taught), the camera's goal is b_T_c = b_T_cd cd_T_o c_T_o^-1; the
//! arm's inverse kinematics gives its joints, a supervised move
//! ([`moment_servo_arm::joint_move`]) takes the arm there, and after it has
//! settled one frame is segmented and its moments make the grid's row
//! ([`moment_servo_workbench::grid::view_row`]). (Turning about the optical
//! centre instead would carry the object out of a 17-degree half field of
//! view long before 40 degrees.)
//!
//! Every node is appended to a journal, `FILE.nodes.csv`, as it is taken:
//! the measured joints, the camera's pose by the joints against its goal,
//! the region's centroid and border distance, and the row. A rerun of the
//! same command resumes from the journal; the grid CSV is written when the
//! last node is in. The segmented frames go to `FILE.frames/`.

use super::grid::ArmGridArgs;
use super::move_arm::{goal_within_limits, interrupt_flag, move_limits, outcome_line, supervised_move};
use super::taught::Taught;
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use moment_servo_arm::Camera;
use moment_servo_arm::camera_uri::open_camera;
use moment_servo_arm::joint_move::MoveLimits;
use moment_servo_arm::udp_arm::UdpArm;
use moment_servo_core::estimator::pose::{Tilt, grid_pose, tilt_of_pose};
use moment_servo_core::estimator::recentre;
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::robot::PoseIkOptions;
use moment_servo_vision::segment::{Pipeline, PipelineConfig, segmented_image};
use moment_servo_workbench::grid::{GRID_ORDER, Grid, GridSpec, columns, view_row};
use nalgebra::{DVector, Isometry3};
use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The journal's first line.
const JOURNAL_MAGIC: &str = "# moment-servo arm grid journal v1";
/// A region this close to the image border (pixels) is cut by it.
const BORDER_MARGIN_PX: f64 = 2.0;

/// The grid's rows taken so far, by node ([`key`]).
type Rows = BTreeMap<(i64, i64), Vec<f64>>;

/// What the journal keeps of a node beyond its row.
struct Taken {
    q_rad: Vec<f64>,
    mu: CentralMoments,
    centroid_px: (f64, f64),
    border_px: f64,
}

/// The cell the grid is taken on.
struct Cell<'a> {
    taught: &'a Taught,
    arm: UdpArm,
    camera: Box<dyn Camera>,
    limits: MoveLimits,
    fraction: f64,
    settle: Duration,
    discard: usize,
    stop: &'a AtomicBool,
    /// The object in the arm's base frame, b_T_o = b_T_cd cd_T_o.
    b_t_o: Isometry3<f64>,
    pipeline: PipelineConfig,
    frames_dir: PathBuf,
}

/// `grid --backend hardware` (the module's doc): `spec` is the grid asked
/// for (its camera and Z_d are replaced by the taught ones), `out` the CSV.
pub fn run(spec: GridSpec, hw: &ArmGridArgs, camera_uri: &str, out: &Path) -> Result<()> {
    let dir = hw.taught.as_deref().context("--backend hardware needs --taught DIR (a folder `moment-servo teach` wrote)")?;
    let robot = hw.robot.as_deref().context("--backend hardware needs --robot (the arm the cell was taught on)")?;
    let arm_uri = hw.arm.as_deref().context("--backend hardware needs --arm udp://HOST:PORT")?;
    if !spec.extra_depths_m.is_empty() {
        bail!("--extra-depths: the grid on the arm is taken at the taught depth alone");
    }
    if !(hw.settle_s.is_finite() && (0.0..=60.0).contains(&hw.settle_s)) {
        bail!("--settle-s must be between 0 and 60 s, got {}", hw.settle_s);
    }
    let taught = Taught::load(dir, robot, false)?;
    let mut limits = move_limits(&taught.robot, hw.speed_fraction)?;
    limits.tolerance_rad = 0.01f64.to_radians();
    let q_taught = taught
        .q_taught
        .clone()
        .context("the taught folder holds no joints.json (taught without --arm): the grid needs the taught view's joints")?;
    let b_t_cd = taught.b_t_cd().context("the taught view's joints")?;
    let spec = GridSpec { camera: taught.calib.intrinsics, depth_m: taught.z_d, renderer: "arm".into(), ..spec };
    let views = spec.views()?;
    let journal = sibling(out, "nodes.csv");
    let frames_dir = sibling(out, "frames");
    let (area_d, mut done) = read_journal(&journal, &spec)?;
    // Every goal solved and checked before the arm moves.
    let order = serpentine(&views, spec.points_per_axis()?);
    let b_t_o = b_t_cd * taught.cd_t_o;
    let mut goals: BTreeMap<(i64, i64), Vec<f64>> = BTreeMap::new();
    let mut prev = q_taught.clone();
    for &(b, g) in std::iter::once(&(0.0, 0.0)).chain(order.iter()) {
        let b_t_c = b_t_o * grid_pose(Tilt::from_deg(b, g), taught.z_d).inverse();
        // Seeds: the node before, the node a row back, the taught view.
        let seeds = [Some(&prev), goals.get(&key(b - spec.step_deg, g)), Some(&q_taught)];
        let mut last = None;
        let q = seeds.into_iter().flatten().find_map(|seed| {
            match taught.robot.inverse_kinematics(&b_t_c, &DVector::from_column_slice(seed), &PoseIkOptions::default()) {
                Ok(q) => Some(q),
                Err(e) => {
                    last = Some(e);
                    None
                }
            }
        });
        let q = match (q, last) {
            (Some(q), _) => q,
            (None, e) => bail!(
                "node ({b}, {g}) deg: the arm cannot put the camera there from the taught view ({}): give a smaller --range-deg",
                e.map_or(String::new(), |e| e.to_string())
            ),
        };
        goal_within_limits(&taught.robot, q.as_slice(), &taught.robot_name).with_context(|| format!("node ({b}, {g}) deg"))?;
        prev = q.as_slice().to_vec();
        goals.insert(key(b, g), prev.clone());
    }
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("cannot create {}", frames_dir.display()))?;
    let cfg = super::arm_link::config(arm_uri, hw.key.as_deref(), hw.insecure, hw.link_timeout_ms, taught.robot.dof())?;
    let addr = cfg.server;
    let (arm, first) = super::arm_link::connect_enabled(cfg)?;
    eprintln!("arm at {addr}: {}, status {}; camera {camera_uri}", taught.robot_name, first.status);
    let camera = open_camera(camera_uri).with_context(|| format!("opening the camera {camera_uri}"))?;
    let stop = interrupt_flag()?;
    let mut pipeline = PipelineConfig::new(0.0, 1.0);
    pipeline.distortion = taught.calib.distortion;
    let mut cell = Cell {
        taught: &taught,
        arm,
        camera,
        limits,
        fraction: hw.speed_fraction,
        settle: Duration::from_secs_f64(hw.settle_s),
        discard: hw.discard,
        stop: &stop,
        b_t_o,
        pipeline,
        frames_dir,
    };
    let order_mu = if spec.recentred { GRID_ORDER + recentre::EXTRA_ORDERS } else { GRID_ORDER };
    let stopped = |e: anyhow::Error, b: f64, g: f64, taken: usize| {
        e.context(format!(
            "grid stopped at node ({b}, {g}) deg, {taken} of {} nodes taken (kept in {}): rerun the same command to resume",
            order.len(),
            journal.display()
        ))
    };
    // The flat view's area a_d, measured first, and kept by the journal.
    let area_d = match area_d {
        Some(a) => a,
        None => {
            let t = cell.take((0.0, 0.0), &goals[&key(0.0, 0.0)], order_mu).map_err(|e| stopped(e, 0.0, 0.0, 0))?;
            start_journal(&journal, &spec, t.mu.area(), taught.robot.dof())?;
            t.mu.area()
        }
    };
    let todo: Vec<(f64, f64)> = order.iter().copied().filter(|n| !done.contains_key(&key(n.0, n.1))).collect();
    if !done.is_empty() {
        eprintln!("resuming {}: {} of {} nodes taken, {} to go", journal.display(), done.len(), order.len(), todo.len());
    }
    let bar = ProgressBar::new(todo.len() as u64)
        .with_style(ProgressStyle::with_template("grid on the arm {bar:40} {pos}/{len} nodes, {eta} left").expect("template"));
    let t0 = Instant::now();
    let cam = taught.calib.intrinsics;
    for (k, &(b, g)) in todo.iter().enumerate() {
        let t = cell.take((b, g), &goals[&key(b, g)], order_mu).map_err(|e| stopped(e, b, g, done.len()))?;
        let row = view_row(&spec, &cam, (b, g, spec.depth_m), &t.mu, area_d, area_d)?;
        let mut line = vec![b, g];
        line.extend(&t.q_rad);
        line.extend(cell.by_joints(&t.q_rad, &goals[&key(b, g)]));
        line.extend([t.centroid_px.0, t.centroid_px.1, t.border_px]);
        line.extend(&row);
        append_line(&journal, &line)?;
        done.insert(key(b, g), row);
        bar.inc(1);
        let left = todo.len() - k - 1;
        if bar.is_hidden() && ((k + 1) % (todo.len() / 10).max(1) == 0 || left == 0) {
            let per = t0.elapsed().as_secs_f64() / (k + 1) as f64;
            eprintln!("grid on the arm: {} of {} nodes, about {:.0} s left", done.len(), order.len(), per * left as f64);
        }
    }
    bar.finish_and_clear();
    // The grid, in the rendered grid's order.
    let rows: Vec<Vec<f64>> = views.iter().map(|&(b, g, _)| done[&key(b, g)].clone()).collect();
    let grid = Grid { spec: spec.clone(), columns: columns(), rows, lines: Vec::new() };
    std::fs::write(out, grid.to_csv()).with_context(|| format!("cannot write {}", out.display()))?;
    let n = spec.points_per_axis()?;
    eprintln!(
        "{} views of the taught object on the arm ({n}x{n} grid, +-{} deg, step {} deg, Z_d = {} m) in {:.0} s -> {}; nodes in {}, frames in {}",
        grid.rows.len(),
        spec.range_deg,
        spec.step_deg,
        spec.depth_m,
        t0.elapsed().as_secs_f64(),
        out.display(),
        journal.display(),
        cell.frames_dir.display()
    );
    // Back to the taught view.
    let back = supervised_move(&mut cell.arm, &q_taught, &cell.limits, &stop)?;
    eprintln!("back at the taught view: {}", outcome_line(&back, &q_taught, cell.fraction));
    Ok(())
}

impl Cell<'_> {
    /// Moves to `goal`, lets the arm settle, drops `discard` frames and
    /// segments the next: the measured joints and the view's moments.
    fn take(&mut self, (b, g): (f64, f64), goal: &[f64], order: usize) -> Result<Taken> {
        let out = supervised_move(&mut self.arm, goal, &self.limits, self.stop)?;
        if let Some(e) = &out.stopped {
            eprintln!("{}", outcome_line(&out, goal, self.fraction));
            bail!("the move to the node stopped: {e}");
        }
        std::thread::sleep(self.settle);
        for _ in 0..self.discard {
            self.camera.frame().context("a frame to discard after the move")?;
        }
        let f = self.camera.frame().context("the node's frame")?;
        let s = self.arm.wait_state(0, Duration::from_secs(2)).context("the arm's joints at the node")?;
        if let Some(fault) = s.status.fault {
            bail!("the arm reported a fault ({fault}) at the node");
        }
        self.taught.check_frame_size(f.width, f.height, "the camera")?;
        let cam = self.taught.calib.intrinsics;
        let mut cfg = self.pipeline;
        cfg.max_value = f64::from((1u32 << f.significant_bits) - 1);
        let mut p = Pipeline::new(cfg, cam);
        p.seed((cam.u0, cam.v0));
        let (m, region) = p.process(&f.view(), order).map_err(|e| anyhow::anyhow!("no object in the frame: {e}"))?;
        let png = self.frames_dir.join(format!("b{b}_g{g}.png"));
        segmented_image(&f, Some(&region)).image.save(&png).with_context(|| format!("cannot write {}", png.display()))?;
        if region.border_px < BORDER_MARGIN_PX {
            bail!(
                "the object is {:.1} px from the image border (at least {BORDER_MARGIN_PX} px): give a smaller --range-deg",
                region.border_px
            );
        }
        let mu = CentralMoments::from_raw(&m).context("the region's moments")?;
        Ok(Taken { q_rad: s.q_rad, mu, centroid_px: region.centroid_px, border_px: region.border_px })
    }

    /// The camera by the measured joints against its goal: the position
    /// and rotation errors (mm, deg), and the tilt (beta, gamma) of the
    /// view by the joints, degrees ([`tilt_of_pose`] of c_T_o = FK(q)^-1 b_T_o).
    fn by_joints(&self, q: &[f64], goal: &[f64]) -> [f64; 4] {
        let fk = |q: &[f64]| self.taught.robot.fk(&DVector::from_column_slice(q));
        let (at, want) = (fk(q), fk(goal));
        let d = want.inverse() * at;
        let (tilt, _) = tilt_of_pose(&(at.inverse() * self.b_t_o));
        [d.translation.vector.norm() * 1e3, d.rotation.angle().to_degrees(), tilt.beta.to_degrees(), tilt.gamma.to_degrees()]
    }
}

/// `FILE.csv` -> `FILE.<ext>`.
fn sibling(out: &Path, ext: &str) -> PathBuf {
    out.with_extension(ext)
}

/// A node's key: (beta, gamma) in thousandths of a degree.
fn key(b: f64, g: f64) -> (i64, i64) {
    ((b * 1e3).round() as i64, (g * 1e3).round() as i64)
}

/// The nodes in the order the arm visits them: beta-major, gamma forth on
/// even rows and back on odd ones, so that consecutive nodes are neighbours.
fn serpentine(views: &[(f64, f64, f64)], n: usize) -> Vec<(f64, f64)> {
    views
        .chunks(n)
        .enumerate()
        .flat_map(|(i, row)| {
            let mut r: Vec<(f64, f64)> = row.iter().map(|v| (v.0, v.1)).collect();
            if i % 2 == 1 {
                r.reverse();
            }
            r
        })
        .collect()
}

/// The journal's header: the magic, the grid's spec and a_d.
fn header(spec: &GridSpec) -> String {
    format!("{JOURNAL_MAGIC}\n# spec = {}\n", serde_json::to_string(spec).expect("a spec serializes"))
}

/// Starts the journal: the header, a_d and the column names.
fn start_journal(path: &Path, spec: &GridSpec, area_d: f64, dof: usize) -> Result<()> {
    let mut cols: Vec<String> = vec!["beta_deg".into(), "gamma_deg".into()];
    cols.extend((1..=dof).map(|j| format!("q{j}_rad")));
    cols.extend(
        ["camera_error_mm", "camera_error_deg", "beta_joints_deg", "gamma_joints_deg", "centroid_u_px", "centroid_v_px", "border_px"]
            .map(String::from),
    );
    cols.extend(columns().into_iter().map(|c| format!("grid_{c}")));
    let text = format!("{}# area_d = {area_d:?}\n{}\n", header(spec), cols.join(","));
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Appends one node's line, flushed to the disk before the next move.
fn append_line(path: &Path, values: &[f64]) -> Result<()> {
    let line: Vec<String> = values.iter().map(|v| format!("{v:?}")).collect();
    let mut f = std::fs::OpenOptions::new().append(true).open(path).with_context(|| format!("cannot append to {}", path.display()))?;
    writeln!(f, "{}", line.join(",")).and_then(|_| f.sync_data()).with_context(|| format!("cannot append to {}", path.display()))
}

/// The journal of an interrupted grid, if any: a_d and the rows taken, by
/// node. A journal of another grid is refused; a line cut short by a crash
/// is dropped.
fn read_journal(path: &Path, spec: &GridSpec) -> Result<(Option<f64>, Rows)> {
    let mut done = BTreeMap::new();
    if !path.exists() {
        return Ok((None, done));
    }
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {shown}"))?;
    let want = header(spec);
    if !text.starts_with(&want) {
        bail!("{shown}: the journal of another grid (its spec is not this one's): remove it, or give another --out");
    }
    let mut lines = text[want.len()..].lines();
    let area_d = lines
        .next()
        .and_then(|l| l.strip_prefix("# area_d = "))
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|a| a.is_finite() && *a > 0.0)
        .with_context(|| format!("{shown}: no `# area_d = ` line: remove it to start the grid afresh"))?;
    let cols = lines.next().map_or(0, |l| l.split(',').count());
    let n_grid = columns().len();
    let complete = text.ends_with('\n');
    let body: Vec<&str> = lines.collect();
    for (i, l) in body.iter().enumerate() {
        let v: Vec<f64> = match l.split(',').map(str::parse::<f64>).collect::<Result<Vec<_>, _>>() {
            Ok(v) if v.len() == cols && cols > n_grid => v,
            _ if i + 1 == body.len() && !complete => break,
            _ => bail!("{shown}: line {} is not a node of this journal", i + 5),
        };
        done.insert(key(v[0], v[1]), v[cols - n_grid..].to_vec());
    }
    if !complete {
        // Cut the partial line, so that the next append starts a line.
        let keep = text.rfind('\n').map_or(0, |i| i + 1);
        std::fs::write(path, &text[..keep]).with_context(|| format!("cannot rewrite {shown}"))?;
    }
    Ok((Some(area_d), done))
}
