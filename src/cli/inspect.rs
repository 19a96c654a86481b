//! `moment-servo inspect`: the user's window into what the controller sees.
use moment_servo_vision::{Density, FrameView, ImageMoments};

use anyhow::{Context, Result, bail};
use moment_servo_core::camera::{Intrinsics, NormalizedPoint};
use moment_servo_core::moments::Moments;
use moment_servo_core::plane::Plane;
use moment_servo_core::polyfile;
use moment_servo_workbench::inspect::{REPORT_ORDER, Report};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["polygon", "image"])))]
pub struct Args {
    /// Polygon file: one vertex `x y` per line, normalized image coordinates,
    /// not closed, either orientation. Blank lines and `#` comments are skipped.
    #[arg(long, value_name = "FILE")]
    polygon: Option<PathBuf>,
    /// 8-bit image (PNG; colour is converted to grey).
    #[arg(long, value_name = "FILE.png")]
    image: Option<PathBuf>,
    /// Binary density: a pixel is the object when its value is > T.
    #[arg(long, value_name = "T", default_value_t = 127, conflicts_with = "polygon")]
    threshold: u8,
    /// Density of image pixels: `binary` (threshold) or `grey` (value/255).
    #[arg(long, value_enum, default_value = "binary", conflicts_with = "polygon")]
    density: DensityArg,
    /// Camera intrinsics (TOML: width, height, px, py, u0, v0). Default: the
    /// JAI CM-030 GE with an 8 mm lens, principal point at the image centre.
    #[arg(long, value_name = "FILE", conflicts_with = "polygon")]
    camera: Option<PathBuf>,
    /// Object plane 1/Z = A x + B y + C, in 1/m.
    #[arg(long, value_name = "A,B,C", default_value = "0,0,1", value_parser = parse_plane, allow_hyphen_values = true)]
    plane: Plane,
    /// JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum DensityArg {
    Binary,
    Grey,
}

/// Why a `--plane` is not `A,B,C`.
#[derive(Debug, thiserror::Error)]
pub enum PlaneArgError {
    /// Not three comma-separated parts.
    #[error("expected three numbers `A,B,C`, got `{0}`")]
    Count(String),
    /// A part is not a number.
    #[error("{name} = `{text}` is not a number")]
    NotNumber { name: &'static str, text: String },
    /// A part is NaN or infinite.
    #[error("{name} = `{text}` is not finite")]
    NotFinite { name: &'static str, text: String },
}

/// Parses `A,B,C`: three finite numbers.
pub fn parse_plane(s: &str) -> Result<Plane, PlaneArgError> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(PlaneArgError::Count(s.into()));
    }
    let mut v = [0.0; 3];
    for (k, (&name, p)) in ["A", "B", "C"].iter().zip(&parts).enumerate() {
        let x: f64 = p.parse().map_err(|_| PlaneArgError::NotNumber { name, text: p.to_string() })?;
        if !x.is_finite() {
            return Err(PlaneArgError::NotFinite { name, text: p.to_string() });
        }
        v[k] = x;
    }
    Ok(Plane::new(v[0], v[1], v[2]))
}

/// Reads a polygon file in normalized image coordinates.
fn read_polygon(path: &Path) -> Result<Vec<NormalizedPoint>> {
    Ok(polyfile::read_xy(path)?.into_iter().map(|[x, y]| NormalizedPoint::new(x, y)).collect())
}

pub fn run(args: Args) -> Result<()> {
    let report = if let Some(path) = &args.polygon {
        let poly = read_polygon(path)?;
        Report::from_polygon(&poly, &args.plane).with_context(|| format!("polygon {}", path.display()))?
    } else {
        let path = args.image.as_ref().expect("clap requires --polygon or --image");
        let img = image::open(path).with_context(|| format!("cannot read image {}", path.display()))?.to_luma8();
        let (w, h) = img.dimensions();
        let cam = match &args.camera {
            Some(c) => {
                let cam = Intrinsics::from_toml_file(c)?;
                if (cam.width, cam.height) != (w, h) {
                    bail!("image {} is {w} x {h} but camera {} is {} x {}", path.display(), c.display(), cam.width, cam.height);
                }
                cam
            }
            None => {
                let d = Intrinsics::default();
                Intrinsics { width: w, height: h, u0: (w as f64 - 1.0) / 2.0, v0: (h as f64 - 1.0) / 2.0, ..d }
            }
        };
        let density = match args.density {
            DensityArg::Binary => Density::Binary { threshold: args.threshold },
            DensityArg::Grey => Density::Grey,
        };
        let view = FrameView::mono8(w as usize, h as usize, img.as_raw());
        let m = Moments::from_image(&view, &cam, density, REPORT_ORDER).with_context(|| format!("image {}", path.display()))?;
        Report::from_moments(&m, &args.plane).with_context(|| format!("image {}", path.display()))?
    };
    if report.alpha.is_none() {
        eprintln!("warning: alpha is ill-defined for this shape (principal axes undetermined)");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.to_table());
    }
    Ok(())
}
