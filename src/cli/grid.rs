//! `moment-servo grid`: render the training grid of a target and write it as CSV.

use super::source::{Imaging, SUPERSAMPLE, make_source};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use moment_servo_core::Named;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::MomentSource;
use moment_servo_core::target::Target;
use moment_servo_workbench::grid::{GridSpec, generate};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// `star`, `whale` or a polygon file in metres (.poly).
    #[arg(long, required_unless_present = "taught")]
    target: Option<String>,
    /// Where the views come from: rendered (sim), or the arm and camera of a
    /// taught cell (hardware, feature `hardware`: --taught, --robot, --arm, --camera).
    #[arg(long, value_enum, default_value = "sim")]
    backend: super::run::Backend,
    #[command(flatten)]
    arm: ArmGridArgs,
    /// beta and gamma run over [-R, R] degrees.
    #[arg(long, value_name = "R", default_value_t = 40.0)]
    range_deg: f64,
    /// Grid spacing, degrees.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    step_deg: f64,
    /// Z_d: depth of the target's centre at the desired pose, metres.
    #[arg(long, value_name = "Z", default_value_t = 0.1)]
    depth: f64,
    /// The camera: its intrinsics (TOML; default the JAI CM-030 GE with an
    /// 8 mm lens), or with --backend hardware its URI (aravis://[DEVICE],
    /// v4l2:///dev/videoN or sim://HOST:PORT).
    #[arg(long, value_name = "FILE|URI")]
    camera: Option<String>,
    /// Where the moments come from.
    #[arg(long, value_parser = super::choice::<Imaging>(), default_value = "exact")]
    renderer: Imaging,
    /// Image each view through the realistic camera instead (the JAI
    /// CM-030 GE model of a scene's `model = "jai"`: blur, distortion
    /// corrected by the pipeline, vignetting, shot and read noise,
    /// quantization, the card on its cluttered table): one still frame per
    /// view, its noise drawn from the view's pose, segmented by the image
    /// pipeline. Overrides --renderer.
    #[arg(long)]
    realistic: bool,
    /// With --realistic: the noise's scale (0: none; 1: the JAI's).
    #[arg(long, value_name = "X", default_value_t = 1.0, requires = "realistic")]
    noise_scale: f64,
    /// Record the features of each view re-centred by a virtual camera
    /// rotation (image centroid on the optical axis), for networks that read
    /// off-centre views that way.
    #[arg(long)]
    recentre: bool,
    /// Also render these depths (metres, comma-separated), on a coarser grid.
    #[arg(long, value_name = "Z,Z,...", value_delimiter = ',')]
    extra_depths: Vec<f64>,
    /// Spacing of the extra depths' grid, degrees.
    #[arg(long, value_name = "S", default_value_t = 2.0)]
    extra_step_deg: f64,
    /// The extra depths' grid spans +-R degrees; default the main range.
    #[arg(long, value_name = "R")]
    extra_range_deg: Option<f64>,
    /// Output CSV.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
}

/// `grid --backend hardware`: the taught cell, its arm and its camera.
#[derive(clap::Args)]
#[cfg_attr(not(feature = "hardware"), allow(dead_code))]
pub struct ArmGridArgs {
    /// With --backend hardware: the taught cell (`moment-servo teach` with --arm): outline, Z_d, calibration, joints.
    #[arg(long, value_name = "DIR")]
    pub taught: Option<PathBuf>,
    /// With --backend hardware: the arm, a shipped robot (puma260, ur5e, fr3), a robot file or a URDF.
    #[arg(long, value_name = "NAME|FILE")]
    pub robot: Option<PathBuf>,
    /// With --backend hardware: the arm server, udp://HOST:PORT.
    #[arg(long, value_name = "udp://HOST:PORT")]
    pub arm: Option<String>,
    /// With --backend hardware: the arm's key file. Without it, only an arm on loopback.
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// With --backend hardware and no key: talk to an arm beyond loopback all the same.
    #[arg(long)]
    pub insecure: bool,
    /// With --backend hardware: the moves' speed cap, this fraction of each joint's speed limit.
    #[arg(long, value_name = "F", default_value_t = 0.1)]
    pub speed_fraction: f64,
    /// With --backend hardware: how long the arm rests at a node before its frame, seconds.
    #[arg(long, value_name = "S", default_value_t = 0.3)]
    pub settle_s: f64,
    /// With --backend hardware: frames dropped after the rest (a camera's queue), before the one kept.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub discard: usize,
    /// With --backend hardware: the arm's state may be this old before the move stops, ms.
    #[arg(long, value_name = "MS", default_value_t = 100)]
    pub link_timeout_ms: u64,
}

pub fn run(args: Args) -> Result<()> {
    super::args::out_file(&args.out, "--out")?;
    if args.backend == super::run::Backend::Hardware {
        return hardware(&args);
    }
    let target = Target::by_name(args.target.as_deref().context("--target: which object to render")?)?;
    let cam = match &args.camera {
        Some(p) => Intrinsics::from_toml_file(Path::new(p))?,
        None => Intrinsics::default(),
    };
    let (source, images, renderer) = if args.realistic {
        let (s, d) = realistic_stills(cam, &target, args.noise_scale)?;
        (s, d, if args.noise_scale == 1.0 { "jai".to_string() } else { format!("jai-noise-x{}", args.noise_scale) })
    } else {
        let (s, d) = make_source(args.renderer, cam, SUPERSAMPLE)?;
        (s, d, args.renderer.name().to_string())
    };
    eprintln!("images: {images}");
    let spec = GridSpec {
        target: target.name.clone(),
        camera: cam,
        range_deg: args.range_deg,
        step_deg: args.step_deg,
        depth_m: args.depth,
        renderer,
        recentred: args.recentre,
        extra_depths_m: args.extra_depths.clone(),
        extra_step_deg: args.extra_step_deg,
        extra_range_deg: args.extra_range_deg.unwrap_or(args.range_deg),
    };
    let n = spec.points_per_axis()?;
    let bar = ProgressBar::new(spec.n_views()? as u64)
        .with_style(ProgressStyle::with_template("grid {bar:40} {pos}/{len} views {elapsed}").expect("template"));
    let t0 = std::time::Instant::now();
    let grid = generate(&spec, &target, source.as_ref(), &|| bar.inc(1))?;
    bar.finish_and_clear();
    std::fs::write(&args.out, grid.to_csv()).with_context(|| format!("cannot write {}", args.out.display()))?;
    eprintln!(
        "{} views of {} ({}x{} grid, +-{} deg, step {} deg, Z_d = {} m{}{}) in {:.2} s -> {}",
        grid.rows.len(),
        spec.target,
        n,
        n,
        spec.range_deg,
        spec.step_deg,
        spec.depth_m,
        if spec.recentred { ", re-centred" } else { "" },
        if spec.extra_depths_m.is_empty() {
            String::new()
        } else {
            format!(", and depths {:?} m every {} deg over +-{} deg", spec.extra_depths_m, spec.extra_step_deg, spec.extra_range_deg)
        },
        t0.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

/// The grid on the arm ([`super::grid_arm`]).
#[cfg(feature = "hardware")]
fn hardware(args: &Args) -> Result<()> {
    if args.target.is_some() || args.realistic {
        anyhow::bail!("--target and --realistic are the rendered grid's: on the arm the object, its camera and Z_d are the taught cell's");
    }
    let camera = args.camera.as_deref().context("--backend hardware needs --camera URI")?;
    let spec = GridSpec {
        target: "taught".into(),
        range_deg: args.range_deg,
        step_deg: args.step_deg,
        recentred: args.recentre,
        extra_depths_m: args.extra_depths.clone(),
        extra_step_deg: args.extra_step_deg,
        extra_range_deg: args.extra_range_deg.unwrap_or(args.range_deg),
        ..GridSpec::paper("taught", Intrinsics::default())
    };
    super::grid_arm::run(spec, &args.arm, camera, &args.out)
}

#[cfg(not(feature = "hardware"))]
fn hardware(_: &Args) -> Result<()> {
    anyhow::bail!("this build has no arm link: build with `cargo build --release --features hardware`")
}

/// The realistic camera's still frames ([`moment_servo_sim::render::StillFrames`]),
/// the JAI defaults with the noise scaled by `noise_scale`.
#[cfg(feature = "sim")]
fn realistic_stills(cam: Intrinsics, target: &Target, noise_scale: f64) -> Result<(Box<dyn MomentSource>, String)> {
    use moment_servo_sim::render::{RealisticCamera, StillFrames};
    use moment_servo_vision::sensor::SensorModel;
    anyhow::ensure!(noise_scale.is_finite() && noise_scale >= 0.0, "--noise-scale must be finite and >= 0, got {noise_scale}");
    let m = SensorModel { noise_scale, ..SensorModel::default() };
    // The period only sets motion blur, which still frames do not have.
    let c = RealisticCamera::new(cam, m, 0.05, target)?;
    Ok((Box::new(StillFrames(c)), format!("realistic JAI CM-030 GE model, still frames (f/{}, noise x{noise_scale})", m.f_number)))
}

#[cfg(not(feature = "sim"))]
fn realistic_stills(_: Intrinsics, _: &Target, _: f64) -> Result<(Box<dyn MomentSource>, String)> {
    anyhow::bail!("--realistic needs the simulator: build with the default feature `sim`")
}
