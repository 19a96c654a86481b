//! The training grid: the target seen at every (beta, gamma) of a square grid
//! (the paper's Section 3 and 6: every integer degree in [-40, 40], target
//! centred at Z_d = 0.1 m, 81 x 81 = 6561 images), one CSV row per view.
//!
//! File format (version 1), UTF-8 text:
//!
//! ```text
//! # moment-servo grid v1
//! # target = star
//! # camera = {"width":656,"height":494,"px":1081.08...,"py":...,"u0":327.5,"v0":246.5}
//! # range_deg = 40
//! # step_deg = 1
//! # depth_m = 0.1
//! # renderer = exact
//! # view = raw
//! # extra_depths_m =
//! # extra_step_deg = 2
//! # extra_range_deg = 48
//! beta_deg,gamma_deg,depth_m,beta_v_deg,gamma_v_deg,area_px,area_ratio,alpha_deg,c1,...,c10,pa20,...,pa05,pd30,...,pd05,sa
//! -40.0,-40.0,0.1,-40.0,-40.0,5967.6...,0.5886...,...
//! ```
//!
//! Rows run beta-major (beta = -range, gamma = -range, -range + step, ...) at
//! Z_d, then the same for each extra depth (on the coarser `extra_step_deg`
//! grid): views the network should also read (NOTES: off the training
//! manifold). `view = recentred` grids record the features of each view
//! re-centred by a virtual camera rotation ([`moment_servo_core::estimator::recentre`]): the image
//! centroid on the optical axis, as a network reading re-centred views will
//! see them; `beta_v_deg, gamma_v_deg` are then the tilt of that virtual
//! camera (the YX part of cd_R_v, [`moment_servo_core::estimator::pose::yx_part`]), the network's
//! training targets (for `raw` grids, equal to beta, gamma).
//! Numbers are written in Rust's shortest round-trip form, so a rerun gives the
//! same bytes and reading gives the same f64. A value that is undefined for a
//! view (a 0/0 ratio) is written `NaN`; `train` refuses rows whose used inputs
//! are not finite. `area_ratio` is a(beta, gamma) / a(0, 0), the tilt factor of
//! the area that the depth estimate divides out (docs/explanation/paper.md, "Eq. 23 takes the tilted area for the parallel one").
//! The SHA-256 of the file's bytes identifies the grid in a network's provenance.

use moment_servo_core::camera::Intrinsics;
use moment_servo_core::estimator::depth::RatioTable;
use moment_servo_core::estimator::features::{self, Feature};
use moment_servo_core::estimator::pose::{Tilt, grid_pose, yx_part};
use moment_servo_core::estimator::recentre;
pub use moment_servo_core::estimator::spec::{GridSpec, SpecError};
use moment_servo_core::moments::CentralMoments;
use moment_servo_core::source::{MomentSource, SourceError};
use moment_servo_core::target::Target;
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::path::Path;
use thiserror::Error;

/// The first line of a grid file.
pub const GRID_MAGIC: &str = "# moment-servo grid v1";

/// Columns before the features.
pub const BASE_COLUMNS: [&str; 8] = ["beta_deg", "gamma_deg", "depth_m", "beta_v_deg", "gamma_v_deg", "area_px", "area_ratio", "alpha_deg"];

/// Errors of making, writing and reading grids. File errors name the file,
/// the line (1-based) and the column.
#[derive(Debug, Error)]
pub enum GridError {
    #[error("grid spec: {0}")]
    Spec(#[from] SpecError),
    #[error("view (beta, gamma) = ({beta_deg}, {gamma_deg}) deg: {source}")]
    Render { beta_deg: f64, gamma_deg: f64, source: SourceError },
    #[error("view (beta, gamma) = ({beta_deg}, {gamma_deg}) deg: {source}")]
    Moments { beta_deg: f64, gamma_deg: f64, source: moment_servo_core::moments::MomentError },
    #[error("cannot read grid {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a moment-servo grid (first line must be `{GRID_MAGIC}`)")]
    NotAGrid { path: String },
    #[error("{path}: header line `# {key} = ...` is missing")]
    MissingMeta { path: String, key: &'static str },
    #[error("{path}, line {line}: `{key}` = `{value}`: {why}")]
    BadMeta { path: String, line: usize, key: String, value: String, why: String },
    #[error("{path}: column `{column}` is missing (columns: {have})")]
    MissingColumn { path: String, column: String, have: String },
    #[error("{path}, line {line}: {got} fields, the header has {expected}")]
    Ragged { path: String, line: usize, got: usize, expected: usize },
    #[error("{path}, line {line}, column `{column}`: `{text}` is not a number")]
    BadNumber { path: String, line: usize, column: String, text: String },
    #[error("{path}, line {line}, column `{column}`: value {value} is not finite")]
    NotFinite { path: String, line: usize, column: String, value: f64 },
    #[error("{path}: {got} data rows, at least {need} are needed")]
    TooFewRows { path: String, got: usize, need: usize },
}

/// A grid in memory: its spec, the column names and one row per view.
#[derive(Debug, Clone)]
pub struct Grid {
    pub spec: GridSpec,
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
    /// File line (1-based) of each row, for error messages; empty for a grid
    /// made in memory.
    pub lines: Vec<usize>,
}

/// The moment order the grid's features need (c1..c10: 5).
pub const GRID_ORDER: usize = 5;

/// One view's features: [area_px, area_ratio, alpha_deg, features...]
/// (see [`BASE_COLUMNS`], [`Feature::all`]) of the real view `mu` and the
/// (possibly re-centred) view `mu_v`. Undefined values are NaN.
fn view_values(mu: &CentralMoments, mu_v: &CentralMoments, cam: &Intrinsics, area_flat: f64, area_d: f64) -> Vec<f64> {
    let mut row = vec![mu.area() * cam.px * cam.py, mu.area() / area_flat];
    row.push(mu.alpha().map(f64::to_degrees).unwrap_or(f64::NAN));
    let ctx = features::Context { desired_area: area_d };
    for f in Feature::all() {
        row.push(features::compute(mu_v, &[f], &ctx).map(|v| v[0]).unwrap_or(f64::NAN));
    }
    row
}

/// Renders the grid with `source`, in parallel over the views (rayon).
/// `tick` is called once per view (a progress bar). Deterministic: the rows
/// come out in grid order whatever the thread schedule.
pub fn generate(spec: &GridSpec, target: &Target, source: &dyn MomentSource, tick: &(dyn Fn() + Sync)) -> Result<Grid, GridError> {
    let views = spec.views()?;
    let cam = *source.intrinsics();
    let order = if spec.recentred { GRID_ORDER + recentre::EXTRA_ORDERS } else { GRID_ORDER };
    let central = |b: f64, g: f64, z: f64| -> Result<CentralMoments, GridError> {
        let pose = grid_pose(Tilt::from_deg(b, g), z);
        let m = source.moments(target, &pose, order).map_err(|source| GridError::Render { beta_deg: b, gamma_deg: g, source })?;
        CentralMoments::from_raw(&m).map_err(|source| GridError::Moments { beta_deg: b, gamma_deg: g, source })
    };
    let area_d = central(0.0, 0.0, spec.depth_m)?.area();
    let mut flat = vec![(spec.depth_m, area_d)];
    for &z in &spec.extra_depths_m {
        flat.push((z, central(0.0, 0.0, z)?.area()));
    }
    let rows: Vec<Result<Vec<f64>, GridError>> = views
        .par_iter()
        .map(|&(b, g, z)| {
            let area_flat = flat.iter().find(|f| f.0 == z).map_or(area_d, |f| f.1);
            let row = view_row(spec, &cam, (b, g, z), &central(b, g, z)?, area_flat, area_d);
            tick();
            row
        })
        .collect();
    let rows = rows.into_iter().collect::<Result<Vec<_>, _>>()?;
    Ok(Grid { spec: spec.clone(), columns: columns(), rows, lines: Vec::new() })
}

/// One row of a grid (the module's columns) for the view (beta, gamma) in
/// degrees at depth z, metres, of central moments `mu` (of order
/// [`GRID_ORDER`], plus [`recentre::EXTRA_ORDERS`] for a re-centred grid):
/// `area_flat` is the normalized area of the fronto-parallel view at z and
/// `area_d` at Z_d. For [`generate`], and for grids a real camera took.
pub fn view_row(
    spec: &GridSpec,
    cam: &Intrinsics,
    (b, g, z): (f64, f64, f64),
    mu: &CentralMoments,
    area_flat: f64,
    area_d: f64,
) -> Result<Vec<f64>, GridError> {
    let tilt = Tilt::from_deg(b, g);
    let (mu_v, tilt_v) = if spec.recentred {
        let (c_r_v, mu_v) =
            recentre::recentre(mu, GRID_ORDER).map_err(|source| GridError::Moments { beta_deg: b, gamma_deg: g, source })?;
        (mu_v, yx_part(&(tilt.cd_r_c() * c_r_v)))
    } else {
        (mu.clone(), tilt)
    };
    let mut row = vec![b, g, z, tilt_v.beta.to_degrees(), tilt_v.gamma.to_degrees()];
    row.extend(view_values(mu, &mu_v, cam, area_flat, area_d));
    Ok(row)
}

/// The grid's column names.
pub fn columns() -> Vec<String> {
    BASE_COLUMNS.iter().map(|s| s.to_string()).chain(Feature::all().iter().map(Feature::to_string)).collect()
}

impl Grid {
    /// The file's text (see the module doc).
    pub fn to_csv(&self) -> String {
        let s = &self.spec;
        let mut out = String::new();
        out.push_str(GRID_MAGIC);
        out.push('\n');
        let cam = serde_json::to_string(&s.camera).expect("intrinsics serialize");
        let _ = writeln!(out, "# target = {}", s.target);
        let _ = writeln!(out, "# camera = {cam}");
        let _ = writeln!(out, "# range_deg = {}", s.range_deg);
        let _ = writeln!(out, "# step_deg = {}", s.step_deg);
        let _ = writeln!(out, "# depth_m = {}", s.depth_m);
        let _ = writeln!(out, "# renderer = {}", s.renderer);
        let _ = writeln!(out, "# view = {}", if s.recentred { "recentred" } else { "raw" });
        let z: Vec<String> = s.extra_depths_m.iter().map(|z| format!("{z:?}")).collect();
        let _ = writeln!(out, "# extra_depths_m = {}", z.join(","));
        let _ = writeln!(out, "# extra_step_deg = {:?}", s.extra_step_deg);
        let _ = writeln!(out, "# extra_range_deg = {:?}", s.extra_range_deg);
        out.push_str(&self.columns.join(","));
        out.push('\n');
        for row in &self.rows {
            for (k, v) in row.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                let _ = write!(out, "{v:?}");
            }
            out.push('\n');
        }
        out
    }

    /// Index of a column.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// Parses a grid file's text; `path` names it in errors.
    pub fn from_csv(text: &str, path: &str) -> Result<Self, GridError> {
        let p = || path.to_string();
        let mut lines = text.lines().enumerate().map(|(k, l)| (k + 1, l.trim_end_matches('\r')));
        match lines.next() {
            Some((_, l)) if l.trim() == GRID_MAGIC => {}
            _ => return Err(GridError::NotAGrid { path: p() }),
        }
        let mut meta: Vec<(usize, String, String)> = Vec::new();
        let mut header: Option<(usize, &str)> = None;
        for (n, l) in lines.by_ref() {
            if let Some(rest) = l.strip_prefix('#') {
                if let Some((k, v)) = rest.split_once('=') {
                    meta.push((n, k.trim().to_string(), v.trim().to_string()));
                }
                continue;
            }
            if l.trim().is_empty() {
                continue;
            }
            header = Some((n, l));
            break;
        }
        let get = |key: &'static str| -> Result<(usize, &str), GridError> {
            meta.iter().find(|(_, k, _)| k == key).map(|(n, _, v)| (*n, v.as_str())).ok_or(GridError::MissingMeta { path: p(), key })
        };
        let num = |key: &'static str| -> Result<f64, GridError> {
            let (line, v) = get(key)?;
            v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| GridError::BadMeta {
                path: p(),
                line,
                key: key.into(),
                value: v.into(),
                why: "expected a finite number".into(),
            })
        };
        let (cam_line, cam_text) = get("camera")?;
        let bad_camera = |why: String| GridError::BadMeta { path: p(), line: cam_line, key: "camera".into(), value: cam_text.into(), why };
        let camera: Intrinsics = serde_json::from_str(cam_text).map_err(|e| bad_camera(e.to_string()))?;
        camera.validate().map_err(|e| bad_camera(e.to_string()))?;
        let (view_line, view) = get("view")?;
        let recentred = match view {
            "raw" => false,
            "recentred" => true,
            other => {
                return Err(GridError::BadMeta {
                    path: p(),
                    line: view_line,
                    key: "view".into(),
                    value: other.into(),
                    why: "expected raw or recentred".into(),
                });
            }
        };
        let (z_line, z_text) = get("extra_depths_m")?;
        let extra_depths_m = if z_text.is_empty() {
            Vec::new()
        } else {
            z_text.split(',').map(|t| t.trim().parse::<f64>()).collect::<Result<Vec<_>, _>>().map_err(|_| GridError::BadMeta {
                path: p(),
                line: z_line,
                key: "extra_depths_m".into(),
                value: z_text.into(),
                why: "expected comma-separated depths in metres".into(),
            })?
        };
        let spec = GridSpec {
            target: get("target")?.1.to_string(),
            camera,
            range_deg: num("range_deg")?,
            step_deg: num("step_deg")?,
            depth_m: num("depth_m")?,
            renderer: get("renderer")?.1.to_string(),
            recentred,
            extra_depths_m,
            extra_step_deg: num("extra_step_deg")?,
            extra_range_deg: num("extra_range_deg")?,
        };
        spec.points_per_axis().map_err(|e| GridError::BadMeta {
            path: p(),
            line: get("range_deg").map(|x| x.0).unwrap_or(0),
            key: "range_deg/step_deg/depth_m".into(),
            value: format!("{}/{}/{}", spec.range_deg, spec.step_deg, spec.depth_m),
            why: e.to_string(),
        })?;
        let (_, header) =
            header.ok_or_else(|| GridError::MissingColumn { path: p(), column: "beta_deg".into(), have: "no header line".into() })?;
        let columns: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        for need in ["beta_deg", "gamma_deg"] {
            if !columns.iter().any(|c| c == need) {
                return Err(GridError::MissingColumn { path: p(), column: need.into(), have: columns.join(",") });
            }
        }
        let mut rows = Vec::new();
        let mut line_of = Vec::new();
        for (n, l) in lines {
            if l.trim().is_empty() || l.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = l.split(',').collect();
            if fields.len() != columns.len() {
                return Err(GridError::Ragged { path: p(), line: n, got: fields.len(), expected: columns.len() });
            }
            let mut row = Vec::with_capacity(fields.len());
            for (f, c) in fields.iter().zip(&columns) {
                let v: f64 =
                    f.trim().parse().map_err(|_| GridError::BadNumber { path: p(), line: n, column: c.clone(), text: f.trim().into() })?;
                row.push(v);
            }
            rows.push(row);
            line_of.push(n);
        }
        Ok(Self { spec, columns, rows, lines: line_of })
    }

    /// Reads a grid file; returns it with the SHA-256 of its bytes (hex).
    pub fn read(path: &Path) -> Result<(Self, String), GridError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| GridError::Io { path: shown.clone(), source })?;
        let text = String::from_utf8(bytes.clone()).map_err(|_| GridError::NotAGrid { path: shown.clone() })?;
        Ok((Self::from_csv(&text, &shown)?, sha256_hex(&bytes)))
    }

    /// The values of the named columns for every row, row-major, checking that
    /// each is finite. `path` names the file in errors (with the row's line).
    pub fn select(&self, names: &[String], path: &str) -> Result<Vec<Vec<f64>>, GridError> {
        let idx: Vec<usize> = names
            .iter()
            .map(|n| {
                self.column_index(n).ok_or_else(|| GridError::MissingColumn {
                    path: path.into(),
                    column: n.clone(),
                    have: self.columns.join(","),
                })
            })
            .collect::<Result<_, _>>()?;
        self.rows
            .iter()
            .enumerate()
            .map(|(r, row)| {
                idx.iter()
                    .zip(names)
                    .map(|(&k, n)| {
                        let v = row[k];
                        if v.is_finite() {
                            Ok(v)
                        } else {
                            let line = self.lines.get(r).copied().unwrap_or(r + 1);
                            Err(GridError::NotFinite { path: path.into(), line, column: n.clone(), value: v })
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

/// SHA-256 of bytes, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().fold(String::with_capacity(64), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The area-ratio table ([`RatioTable`]) of a grid: from its beta_deg, gamma_deg, area_ratio at Z_d (rows
/// beta-major, as the grid writes them).
pub fn ratio_table(grid: &Grid) -> Option<RatioTable> {
    let axis = grid.spec.axis_deg().ok()?;
    let n = axis.len();
    let (kb, kg, kz, kr) =
        (grid.column_index("beta_deg")?, grid.column_index("gamma_deg")?, grid.column_index("depth_m")?, grid.column_index("area_ratio")?);
    let rows: Vec<&Vec<f64>> = grid.rows.iter().filter(|r| r[kz] == grid.spec.depth_m).collect();
    if rows.len() != n * n {
        return None;
    }
    for (k, r) in rows.iter().enumerate() {
        if r[kb] != axis[k / n] || r[kg] != axis[k % n] {
            return None;
        }
    }
    RatioTable::new(axis, rows.iter().map(|r| r[kr]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use moment_servo_core::source::ExactCamera;

    fn spec(range: f64, step: f64) -> GridSpec {
        GridSpec { range_deg: range, step_deg: step, ..GridSpec::paper("whale", Intrinsics::default()) }
    }

    #[test]
    fn axis_has_the_papers_81_points() {
        let a = spec(40.0, 1.0).axis_deg().unwrap();
        assert_eq!(a.len(), 81);
        assert_eq!((a[0], a[40], a[80]), (-40.0, 0.0, 40.0));
        assert!(spec(40.0, 3.0).axis_deg().is_err());
        assert!(spec(40.0, 0.0).axis_deg().is_err());
    }

    #[test]
    fn csv_round_trips_exactly() {
        let t = Target::whale().unwrap();
        let src = ExactCamera { cam: Intrinsics::default() };
        let g = generate(&spec(20.0, 10.0), &t, &src, &|| {}).unwrap();
        assert_eq!(g.rows.len(), 25);
        let text = g.to_csv();
        let back = Grid::from_csv(&text, "mem").unwrap();
        assert_eq!(back.spec, g.spec);
        assert_eq!(back.columns, g.columns);
        for (a, b) in g.rows.iter().zip(&back.rows) {
            for (x, y) in a.iter().zip(b) {
                assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()));
            }
        }
        assert_eq!(back.to_csv(), text);
        // The fronto-parallel view has area ratio 1.
        let k = back.column_index("area_ratio").unwrap();
        assert_eq!(back.rows[12][k], 1.0);
    }

    #[test]
    fn bad_files_are_named_errors() {
        let t = Target::whale().unwrap();
        let src = ExactCamera { cam: Intrinsics::default() };
        let text = generate(&spec(10.0, 10.0), &t, &src, &|| {}).unwrap().to_csv();
        assert!(matches!(Grid::from_csv("hello", "f"), Err(GridError::NotAGrid { .. })));
        let no_target = text.replace("# target = whale\n", "");
        assert!(matches!(Grid::from_csv(&no_target, "f"), Err(GridError::MissingMeta { key: "target", .. })));
        let bad_num = text.replacen("\n-10.0,", "\n-1x,", 1);
        let e = Grid::from_csv(&bad_num, "f").unwrap_err().to_string();
        assert!(e.contains("line 13") && e.contains("beta_deg") && e.contains("-1x"), "{e}");
        let g = Grid::from_csv(&text, "f").unwrap();
        let e = g.select(&["c99".to_string()], "f").unwrap_err();
        assert!(matches!(e, GridError::MissingColumn { .. }));
    }
}
