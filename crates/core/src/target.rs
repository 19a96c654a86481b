//! Planar targets: an outline (polygon) or a mask image in the object plane,
//! and their exact perspective projection into the camera.
//!
//! Object frame `o`: the target lies in the plane z_o = 0, origin at the
//! target's centroid, x_o and y_o along the image's x and y when the camera
//! looks at it fronto-parallel (c_T_o = identity rotation, translation (0, 0, Z)).

use crate::camera::{Intrinsics, NormalizedPoint};
use crate::moments::{CentralMoments, MomentError};
use crate::polyfile::{self, PolyFileError};
use nalgebra::{Isometry3, Point2, Point3};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of targets and their projection.
#[derive(Debug, Error)]
pub enum TargetError {
    #[error(transparent)]
    File(#[from] PolyFileError),
    #[error("target {name}: {source}")]
    Shape { name: String, source: MomentError },
    #[error("cannot read mask {path}: {message}")]
    MaskRead { path: String, message: String },
    #[error("mask {path} has no white (> 127) pixel: an empty target")]
    EmptyMask { path: String },
    #[error("mask {path}: physical size must be finite and > 0 metres, got {width_m} x {height_m}")]
    MaskSize { path: String, width_m: f64, height_m: f64 },
    #[error("unknown target `{0}`: expected star, whale, a polygon file (.poly) or a mask (.png)")]
    Unknown(String),
    #[error("target {name}: the outline is not a simple polygon (it crosses itself), so it cannot be filled")]
    NotSimple { name: String },
    #[error("the target is behind or too close to the camera (a vertex at depth {depth_m:.3e} m)")]
    BehindCamera { depth_m: f64 },
}

/// A binary mask image and the physical size it covers, centred on the origin.
#[derive(Debug, Clone)]
pub struct Mask {
    /// Unique per loaded mask (clones share it): lets a renderer cache the texture.
    pub id: u64,
    pub image: image::GrayImage,
    /// Physical width and height of the whole image, metres.
    pub width_m: f64,
    pub height_m: f64,
}

/// What the target is made of.
#[derive(Debug, Clone)]
pub enum Shape {
    /// An outline in the object plane, metres, counter-clockwise (x right,
    /// y down: as seen on the image), with its triangulation (index triples).
    Polygon { outline: Vec<Point2<f64>>, triangles: Vec<[u32; 3]> },
    /// A mask drawn as a texture (white = target).
    Mask(Mask),
}

/// A planar target.
#[derive(Debug, Clone)]
pub struct Target {
    pub name: String,
    pub shape: Shape,
}

/// Directory of the shipped target files.
pub fn targets_dir() -> PathBuf {
    crate::data_dir().join("scenes/targets")
}

impl Target {
    /// The paper's star: scenes/targets/star.poly (centrally symmetric,
    /// elongated so alpha is defined: docs/explanation/paper.md, "Rotation invariants cannot read the star" and "The star is stretched").
    pub fn star() -> Result<Self, TargetError> {
        Self::shipped("star")
    }

    /// The paper's whale: scenes/targets/whale.poly (no symmetry).
    pub fn whale() -> Result<Self, TargetError> {
        Self::shipped("whale")
    }

    /// The paper's outline scenes/targets/NAME.poly, compiled into the
    /// library, so it needs no file at run time.
    fn shipped(name: &str) -> Result<Self, TargetError> {
        let path = format!("scenes/targets/{name}.poly");
        let text = match name {
            "star" => include_str!("../../../scenes/targets/star.poly"),
            "whale" => include_str!("../../../scenes/targets/whale.poly"),
            _ => return Err(TargetError::Unknown(name.into())),
        };
        let pts = polyfile::parse_xy(text, &path)?.into_iter().map(|[x, y]| Point2::new(x, y)).collect();
        Self::from_polygon(name, pts)
    }

    /// `star`, `whale`, or a polygon file (`.poly` or `.txt`); masks are
    /// read by [`Target::from_mask_png`].
    pub fn by_name(spec: &str) -> Result<Self, TargetError> {
        match spec {
            "star" => Self::star(),
            "whale" => Self::whale(),
            s if s.ends_with(".poly") || s.ends_with(".txt") => {
                let name = Path::new(s).file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                Self::from_polygon_file(Path::new(s), &name)
            }
            s => Err(TargetError::Unknown(s.into())),
        }
    }

    /// An outline file in metres (see [`crate::polyfile`]), re-centred on its
    /// centroid. Errors: unreadable file, bad line, fewer than 3 vertices, zero area.
    pub fn from_polygon_file(path: &Path, name: &str) -> Result<Self, TargetError> {
        let pts: Vec<Point2<f64>> = polyfile::read_xy(path)?.into_iter().map(|[x, y]| Point2::new(x, y)).collect();
        Self::from_polygon(name, pts)
    }

    /// An outline in metres, re-centred on its centroid.
    pub fn from_polygon(name: &str, pts: Vec<Point2<f64>>) -> Result<Self, TargetError> {
        let as_norm: Vec<NormalizedPoint> = pts.iter().map(|p| NormalizedPoint::new(p.x, p.y)).collect();
        let mu = CentralMoments::from_polygon(&as_norm, 1).map_err(|source| TargetError::Shape { name: name.into(), source })?;
        let (gx, gy) = (mu.xg(), mu.yg());
        let mut outline: Vec<Point2<f64>> = pts.into_iter().map(|p| Point2::new(p.x - gx, p.y - gy)).collect();
        if signed_area(&outline) < 0.0 {
            outline.reverse();
        }
        let triangles = triangulate(&outline).ok_or_else(|| TargetError::NotSimple { name: name.into() })?;
        Ok(Self { name: name.into(), shape: Shape::Polygon { outline, triangles } })
    }

    /// A PNG mask (white, > 127, is the target) covering `width_m` x `height_m`
    /// metres, centred on the object origin.
    pub fn from_mask_png(path: &Path, width_m: f64, height_m: f64) -> Result<Self, TargetError> {
        let shown = path.display().to_string();
        if !(width_m.is_finite() && width_m > 0.0 && height_m.is_finite() && height_m > 0.0) {
            return Err(TargetError::MaskSize { path: shown, width_m, height_m });
        }
        let image = image::open(path).map_err(|e| TargetError::MaskRead { path: shown.clone(), message: e.to_string() })?.to_luma8();
        if !image.pixels().any(|p| p.0[0] > 127) {
            return Err(TargetError::EmptyMask { path: shown });
        }
        let name = path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Ok(Self { name, shape: Shape::Mask(Mask { id, image, width_m, height_m }) })
    }

    /// Whether the outline is its own image under a half turn about the
    /// target's origin (every vertex v has -v among the vertices, to 1e-9 of
    /// the target's size): such a target looks the same from a pose and from
    /// that pose turned by pi about its normal. `false` for masks.
    pub fn is_centrally_symmetric(&self) -> bool {
        let Some(v) = self.polygon() else { return false };
        let size = v.iter().map(|p| p.coords.norm()).fold(0.0, f64::max);
        v.iter().all(|p| v.iter().any(|q| (p.coords + q.coords).norm() <= 1e-9 * size))
    }

    /// The outline, if the target is a polygon.
    pub fn polygon(&self) -> Option<&[Point2<f64>]> {
        match &self.shape {
            Shape::Polygon { outline, .. } => Some(outline),
            Shape::Mask(_) => None,
        }
    }

    /// Area in the object plane, m^2 (for a mask: white pixels times pixel area).
    pub fn area_m2(&self) -> f64 {
        match &self.shape {
            Shape::Polygon { outline, .. } => signed_area(outline).abs(),
            Shape::Mask(m) => {
                let white = m.image.pixels().filter(|p| p.0[0] > 127).count() as f64;
                white * m.width_m * m.height_m / (m.image.width() as f64 * m.image.height() as f64)
            }
        }
    }

    /// The outline's vertices in the camera frame, P_c = c_T_o P_o.
    pub fn vertices_in_camera(&self, c_t_o: &Isometry3<f64>) -> Vec<Point3<f64>> {
        match &self.shape {
            Shape::Polygon { outline, .. } => outline.iter().map(|q| c_t_o * Point3::new(q.x, q.y, 0.0)).collect(),
            Shape::Mask(m) => {
                let (w, h) = (m.width_m / 2.0, m.height_m / 2.0);
                [(-w, -h), (w, -h), (w, h), (-w, h)].iter().map(|&(x, y)| c_t_o * Point3::new(x, y, 0.0)).collect()
            }
        }
    }
}

/// The exact image of a polygon target in the camera, clipped to the image
/// rectangle (pixel edges -1/2 .. width - 1/2): the "analytic camera". Errors
/// for a mask target (no outline), a vertex behind the camera, or nothing left
/// in view.
pub fn image_polygon(
    target: &Target,
    cam: &crate::camera::Intrinsics,
    c_t_o: &Isometry3<f64>,
) -> Result<Vec<NormalizedPoint>, TargetError> {
    let outline = target.polygon().ok_or_else(|| TargetError::Unknown(format!("{} (a mask has no outline)", target.name)))?;
    let img = project_polygon(c_t_o, outline)?;
    let (x0, x1) = ((-0.5 - cam.u0) / cam.px, (cam.width as f64 - 0.5 - cam.u0) / cam.px);
    let (y0, y1) = ((-0.5 - cam.v0) / cam.py, (cam.height as f64 - 0.5 - cam.v0) / cam.py);
    Ok(clip_to_box(&img, x0, x1, y0, y1))
}

/// Shoelace area, positive for counter-clockwise (in the x-right, y-up sense).
pub fn signed_area(p: &[Point2<f64>]) -> f64 {
    let n = p.len();
    (0..n).map(|k| p[k].x * p[(k + 1) % n].y - p[(k + 1) % n].x * p[k].y).sum::<f64>() / 2.0
}

fn cross(o: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Ear-clipping triangulation of a simple polygon of positive signed area.
/// A projective map (the camera) preserves the triangulation, so it is done
/// once, in the object plane. `None` if no ear is found (a self-crossing
/// outline). Collinear vertices are clipped as flat ears.
pub fn triangulate(poly: &[Point2<f64>]) -> Option<Vec<[u32; 3]>> {
    let mut idx: Vec<usize> = (0..poly.len()).collect();
    let mut out = Vec::with_capacity(poly.len().saturating_sub(2));
    let scale = poly.iter().fold(0.0f64, |m, p| m.max(p.x.abs()).max(p.y.abs())).max(f64::MIN_POSITIVE);
    let eps = 1e-12 * scale * scale;
    while idx.len() > 3 {
        let n = idx.len();
        let ear = (0..n).find(|&k| {
            let (a, b, c) = (poly[idx[(k + n - 1) % n]], poly[idx[k]], poly[idx[(k + 1) % n]]);
            let turn = cross(a, b, c);
            if turn < -eps {
                return false; // reflex vertex
            }
            if turn <= eps {
                return true; // flat: clipping it removes no area
            }
            // No other vertex inside or on the triangle (a, b, c).
            (0..n).filter(|&m| m != k && m != (k + n - 1) % n && m != (k + 1) % n).all(|m| {
                let p = poly[idx[m]];
                !(cross(a, b, p) >= -eps && cross(b, c, p) >= -eps && cross(c, a, p) >= -eps)
            })
        })?;
        let n = idx.len();
        out.push([idx[(ear + n - 1) % n] as u32, idx[ear] as u32, idx[(ear + 1) % n] as u32]);
        idx.remove(ear);
    }
    if idx.len() == 3 {
        out.push([idx[0] as u32, idx[1] as u32, idx[2] as u32]);
    }
    Some(out)
}

/// Smallest depth a projected vertex may have, metres.
pub const MIN_DEPTH_M: f64 = 1e-4;

/// How far the target's image stays inside the image rectangle at c_T_o:
/// the smallest distance, in pixels, from a projected vertex (of the outline,
/// or of a mask's rectangle) to the border, negative once a vertex is outside,
/// and the axis ("u" or "v") of that distance. The border is the outer edge
/// of the outermost pixels: u = -1/2 and u = width - 1/2 (likewise v).
pub fn view_margin_px(target: &Target, cam: &Intrinsics, c_t_o: &Isometry3<f64>) -> Result<(f64, &'static str), TargetError> {
    let pts: Vec<NormalizedPoint> = match target.polygon() {
        Some(outline) => project_polygon(c_t_o, outline)?,
        None => target.vertices_in_camera(c_t_o).iter().map(|p| NormalizedPoint::new(p.x / p.z, p.y / p.z)).collect(),
    };
    let (w, h) = (cam.width as f64, cam.height as f64);
    let mut best = (f64::INFINITY, "u");
    for p in pts {
        let q = cam.to_pixel(p);
        for (m, axis) in [(q.u + 0.5, "u"), (w - 0.5 - q.u, "u"), (q.v + 0.5, "v"), (h - 0.5 - q.v, "v")] {
            if m < best.0 {
                best = (m, axis);
            }
        }
    }
    Ok(best)
}

/// Exact perspective projection of a polygon outline: straight edges stay
/// straight, so the image of the polygon is the polygon of the projected
/// vertices (x = X/Z, y = Y/Z). Errors if any vertex is behind the camera or
/// closer than [`MIN_DEPTH_M`].
pub fn project_polygon(c_t_o: &Isometry3<f64>, outline: &[Point2<f64>]) -> Result<Vec<NormalizedPoint>, TargetError> {
    outline
        .iter()
        .map(|q| {
            let p = c_t_o * Point3::new(q.x, q.y, 0.0);
            if !(p.z >= MIN_DEPTH_M) {
                return Err(TargetError::BehindCamera { depth_m: p.z });
            }
            Ok(NormalizedPoint::new(p.x / p.z, p.y / p.z))
        })
        .collect()
}

/// Clips a polygon to the axis-aligned box [x0, x1] x [y0, y1]
/// (Sutherland-Hodgman; a convex clip window keeps any simple polygon's
/// clipped area exact). Returns fewer than 3 points when nothing is left.
pub fn clip_to_box(poly: &[NormalizedPoint], x0: f64, x1: f64, y0: f64, y1: f64) -> Vec<NormalizedPoint> {
    let mut out: Vec<NormalizedPoint> = poly.to_vec();
    // Each edge of the window: inside test and intersection.
    type SignedDistance = fn(&NormalizedPoint, f64) -> f64;
    let edges: [(SignedDistance, f64); 4] = [(|p, c| p.x - c, x0), (|p, c| c - p.x, x1), (|p, c| p.y - c, y0), (|p, c| c - p.y, y1)];
    for (dist, c) in edges {
        if out.is_empty() {
            break;
        }
        let input = std::mem::take(&mut out);
        for k in 0..input.len() {
            let (a, b) = (input[k], input[(k + 1) % input.len()]);
            let (da, db) = (dist(&a, c), dist(&b, c));
            if da >= 0.0 {
                out.push(a);
            }
            if (da >= 0.0) != (db >= 0.0) {
                let t = da / (da - db);
                out.push(NormalizedPoint::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::moments::Moments;
    use nalgebra::{Translation3, UnitQuaternion};

    fn desired_area_px(t: &Target) -> f64 {
        let cam = Intrinsics::default();
        let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.1), UnitQuaternion::identity());
        let img = project_polygon(&pose, t.polygon().unwrap()).unwrap();
        Moments::from_polygon(&img, 0).unwrap().area() * cam.px * cam.py
    }

    #[test]
    fn shipped_targets_have_the_papers_desired_areas() {
        assert!((desired_area_px(&Target::star().unwrap()) - 10138.0).abs() < 1.0);
        assert!((desired_area_px(&Target::whale().unwrap()) - 16655.0).abs() < 1.0);
    }

    #[test]
    fn star_is_centrally_symmetric_and_elongated() {
        let star = Target::star().unwrap();
        let p: Vec<NormalizedPoint> = star.polygon().unwrap().iter().map(|q| NormalizedPoint::new(q.x, q.y)).collect();
        let mu = CentralMoments::from_polygon(&p, 3).unwrap();
        for (i, j) in [(3, 0), (2, 1), (1, 2), (0, 3)] {
            assert!(mu.mu(i, j).abs() < 1e-12 * mu.mu(2, 0).powf(1.5), "odd moment mu{i}{j}");
        }
        let (m20, m02, m11) = (mu.mu(2, 0), mu.mu(0, 2), mu.mu(1, 1));
        let d = ((m20 - m02).powi(2) + 4.0 * m11 * m11).sqrt();
        assert!((m20 + m02 + d) / (m20 + m02 - d) >= 1.3);
        assert!(mu.alpha().is_ok());
    }

    #[test]
    fn whale_is_a_rich_non_symmetric_outline() {
        let whale = Target::whale().unwrap();
        let p = whale.polygon().unwrap();
        assert!(p.len() >= 40);
        let q: Vec<NormalizedPoint> = p.iter().map(|v| NormalizedPoint::new(v.x, v.y)).collect();
        let mu = CentralMoments::from_polygon(&q, 3).unwrap();
        let s = mu.mu(2, 0).powf(1.5);
        assert!(mu.mu(3, 0).abs() > 1e-3 * s || mu.mu(0, 3).abs() > 1e-3 * s, "no odd-moment asymmetry");
    }

    #[test]
    fn clipping_keeps_the_inside() {
        let sq: Vec<NormalizedPoint> =
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].iter().map(|&(x, y)| NormalizedPoint::new(x, y)).collect();
        let c = clip_to_box(&sq, 0.0, 2.0, -0.5, 0.5);
        assert!((Moments::from_polygon(&c, 0).unwrap().area() - 1.0).abs() < 1e-15);
        assert!(clip_to_box(&sq, 2.0, 3.0, 0.0, 1.0).len() < 3);
    }

    #[test]
    fn triangulation_covers_the_outline() {
        for t in [Target::star().unwrap(), Target::whale().unwrap()] {
            let Shape::Polygon { outline, triangles } = &t.shape else { unreachable!() };
            assert_eq!(triangles.len(), outline.len() - 2);
            let sum: f64 = triangles.iter().map(|tri| signed_area(&tri.map(|i| outline[i as usize]))).sum();
            assert!((sum - signed_area(outline)).abs() < 1e-12 * signed_area(outline), "{}", t.name);
        }
        let bowtie = vec![Point2::new(0.0, 0.0), Point2::new(1.0, 1.0), Point2::new(1.0, 0.0), Point2::new(0.0, 1.0)];
        assert!(matches!(Target::from_polygon("bowtie", bowtie), Err(TargetError::NotSimple { .. }) | Err(TargetError::Shape { .. })));
    }

    #[test]
    fn behind_the_camera_is_an_error() {
        let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, -0.1), UnitQuaternion::identity());
        let star = Target::star().unwrap();
        assert!(matches!(project_polygon(&pose, star.polygon().unwrap()), Err(TargetError::BehindCamera { .. })));
    }
}
