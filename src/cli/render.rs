//! `moment-servo render`: the camera image of a target from a given pose.

use anyhow::{Context, Result, bail};
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::target::Target;
use moment_servo_sim::render::{RealisticCamera, Renderer, RendererKind, gray_image};
use moment_servo_vision::sensor::CameraModel;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::path::PathBuf;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum At {
    Initial,
    Desired,
}

#[derive(clap::Args)]
pub struct Args {
    /// A scene file or shipped task (task1..task4): render its target at the
    /// pose `--at` names, as the scene's camera images it (the realistic JAI
    /// model of the task scenes: optics, noise, the card on a cluttered table).
    #[arg(value_name = "SCENE.toml", requires = "at")]
    scene: Option<PathBuf>,
    /// Which pose of the scene.
    #[arg(long, value_enum)]
    at: Option<At>,
    /// With a scene: image through the ideal camera (the target alone, by
    /// `--renderer`) even where the scene sets the realistic one.
    #[arg(long, requires = "scene")]
    ideal_camera: bool,
    /// Target: `star`, `whale`, or a polygon file (.poly, metres).
    #[arg(long, default_value = "star", conflicts_with = "mask")]
    target: String,
    /// A PNG mask target (white = target) instead of a polygon.
    #[arg(long, value_name = "FILE.png", requires = "mask_size")]
    mask: Option<PathBuf>,
    /// Physical size of the mask image, metres.
    #[arg(long, value_name = "W,H", value_parser = parse_pair)]
    mask_size: Option<(f64, f64)>,
    /// Target position in the camera frame (c_t_o), metres.
    #[arg(long, value_name = "X,Y,Z", default_value = "0,0,0.1", value_parser = parse_triple, allow_hyphen_values = true)]
    translation: [f64; 3],
    /// Target orientation in the camera frame, c_R_o = Rz(rz) Ry(ry) Rx(rx), degrees.
    #[arg(long, value_name = "RX,RY,RZ", default_value = "0,0,0", value_parser = parse_triple, allow_hyphen_values = true)]
    rotation_deg: [f64; 3],
    /// Camera intrinsics (TOML); default the JAI CM-030 GE with an 8 mm lens.
    #[arg(long, value_name = "FILE")]
    camera: Option<PathBuf>,
    /// Which rasterizer draws the image.
    #[arg(long, value_parser = super::choice::<RendererKind>(), default_value = "auto")]
    renderer: RendererKind,
    /// Samples per pixel side: 1 binary, 4 anti-aliased (16 levels).
    #[arg(long, default_value_t = 4)]
    supersample: u32,
    /// Output PNG.
    #[arg(long, value_name = "FILE.png")]
    out: PathBuf,
}

/// Why an argument is not its comma-separated numbers.
#[derive(Debug, thiserror::Error)]
enum NumbersError {
    /// A part is not a number.
    #[error("`{0}` is not a number")]
    NotNumber(String),
    /// Not the number of parts the argument takes.
    #[error("expected {n} comma-separated numbers, got `{text}`")]
    Count { n: usize, text: String },
    /// A part is NaN or infinite.
    #[error("`{0}` is not finite")]
    NotFinite(f64),
}

fn numbers(s: &str, n: usize) -> Result<Vec<f64>, NumbersError> {
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>().map_err(|_| NumbersError::NotNumber(p.trim().into()))).collect::<Result<_, _>>()?;
    if v.len() != n {
        return Err(NumbersError::Count { n, text: s.into() });
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(NumbersError::NotFinite(*x));
    }
    Ok(v)
}

fn parse_triple(s: &str) -> Result<[f64; 3], NumbersError> {
    let v = numbers(s, 3)?;
    Ok([v[0], v[1], v[2]])
}

fn parse_pair(s: &str) -> Result<(f64, f64), NumbersError> {
    let v = numbers(s, 2)?;
    Ok((v[0], v[1]))
}

/// c_T_o from a translation and Rz Ry Rx angles in degrees.
pub fn pose(translation: [f64; 3], rotation_deg: [f64; 3]) -> Isometry3<f64> {
    let [rx, ry, rz] = rotation_deg.map(f64::to_radians);
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rz)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ry)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rx);
    Isometry3::from_parts(Translation3::new(translation[0], translation[1], translation[2]), r)
}

pub fn run(args: Args) -> Result<()> {
    let (cam, target, c_t_o) = if let Some(path) = &args.scene {
        let scene = moment_servo_workbench::scene::Scene::open(path)?;
        let pose = match args.at {
            Some(At::Initial) => scene.initial.c_t_o,
            _ => scene.desired.c_t_o,
        };
        let imaging = moment_servo_workbench::resolve::Imaging::Auto;
        if let CameraModel::Realistic(m) = moment_servo_workbench::resolve::camera_model(&scene, imaging, args.ideal_camera) {
            // The frame the servo would segment, and what the pipeline finds in it.
            let camera = RealisticCamera::new(scene.camera, m, scene.period_s, &scene.target)?;
            let (frame, region) = camera.frame_and_region(&scene.target, &pose)?;
            eprintln!("camera: realistic JAI CM-030 GE model (f/{}, {} bits, seed {})", m.f_number, m.bit_depth, m.seed);
            match region {
                Some(r) => eprintln!(
                    "segmented: {} px at ({:.1}, {:.1}) px, threshold {:.1} DN, {} components",
                    r.pixels, r.centroid_px.0, r.centroid_px.1, r.threshold, r.components
                ),
                None => eprintln!("segmented: no target region found"),
            }
            gray_image(&frame).save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
            println!("{}", args.out.display());
            return Ok(());
        }
        (scene.camera, scene.target, pose)
    } else {
        let cam = match &args.camera {
            Some(p) => Intrinsics::from_toml_file(p)?,
            None => Intrinsics::default(),
        };
        let target = match (&args.mask, args.mask_size) {
            (Some(m), Some((w, h))) => Target::from_mask_png(m, w, h)?,
            (Some(_), None) => bail!("--mask needs --mask-size W,H"),
            _ => Target::by_name(&args.target)?,
        };
        (cam, target, pose(args.translation, args.rotation_deg))
    };
    let renderer = Renderer::new(args.renderer, cam, args.supersample)?;
    eprintln!("renderer: {}", renderer.describe());
    let img = renderer.render(&target, &c_t_o)?;
    img.save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    println!("{}", args.out.display());
    Ok(())
}
