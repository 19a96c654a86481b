//! The outline `learn` starts from: a polygon file in metres (see
//! `moment_servo_core::polyfile`), a built-in target's outline, or the
//! boundary traced from a mask image; and the checks that refuse a bad file
//! before any work, each naming the file and the line.

use moment_servo_core::camera::{Intrinsics, NormalizedPoint};
use moment_servo_core::polyfile::{self, PolyFileError};
use moment_servo_core::target::{Target, TargetError, signed_area};
use nalgebra::Point2;
use std::path::Path;
use thiserror::Error;

/// Why an outline cannot be learned from, before any work. Each names the
/// file and, where one vertex or edge is at fault, its line.
#[derive(Debug, Error)]
pub enum OutlineError {
    #[error(transparent)]
    File(#[from] PolyFileError),
    #[error(transparent)]
    Target(#[from] TargetError),
    #[error("{path}: {n} vertices; an outline needs at least 3")]
    TooFew { path: String, n: usize },
    #[error("{path}:{line}: the vertex repeats the one of line {previous} (an edge of zero length)")]
    Repeated { path: String, line: usize, previous: usize },
    #[error(
        "{path}:{last}: the outline is not closed: the edge from its last vertex (line {last}) back to its first (line {first}) is {gap_m:.4} m long, {times:.1} times its longest other edge; add the missing vertices, or end the file where it began"
    )]
    NotClosed { path: String, first: usize, last: usize, gap_m: f64, times: f64 },
    #[error(
        "{path}:{a}: the edge from line {a} to line {a_next} crosses the edge from line {b} to line {b_next}: the outline intersects itself"
    )]
    Crossing { path: String, a: usize, a_next: usize, b: usize, b_next: usize },
    #[error("{path}: the outline encloses no area")]
    NoArea { path: String },
    #[error(
        "{path}:{line}: the vertex ({x}, {y}) lies {outside_px:.0} px outside the image of the desired view at Z_d = {depth_m} m, where the camera sees {view_w_m:.4} x {view_h_m:.4} m: the outline spans {span_w_m:.4} x {span_h_m:.4}; the file must be in metres (a file in millimetres is 1000 times too large), or the desired depth larger (--depth)"
    )]
    TooLarge {
        path: String,
        line: usize,
        x: f64,
        y: f64,
        outside_px: f64,
        depth_m: f64,
        view_w_m: f64,
        view_h_m: f64,
        span_w_m: f64,
        span_h_m: f64,
    },
    #[error(
        "{path}: the outline covers {area_px:.1} px at the desired view (Z_d = {depth_m} m; it spans {span_w_m:.2e} x {span_h_m:.2e}): too small for its moments to be measured; the file must be in metres, or the desired depth smaller (--depth)"
    )]
    TooSmall { path: String, area_px: f64, depth_m: f64, span_w_m: f64, span_h_m: f64 },
    #[error(
        "{path}:{line}: at the grid's tilt (beta, gamma) = ({beta_deg}, {gamma_deg}) deg and Z = {depth_m} m this vertex leaves the image, so that view's moments would be of a clipped outline; make the desired depth larger (--depth) or the grid's range smaller (--range-deg)"
    )]
    LeavesView { path: String, line: usize, beta_deg: f64, gamma_deg: f64, depth_m: f64 },
    #[error(
        "mask {path}: the white region touches the image border at pixel ({u}, {v}), so its outline is not closed; pad the image with black"
    )]
    MaskOpen { path: String, u: u32, v: u32 },
    #[error("mask {path}: its physical size is needed (the width and height the whole image covers, metres)")]
    MaskSize { path: String },
    #[error("mask {path}: the white region has {holes} hole(s); a target's outline must be one simple polygon (fill the holes)")]
    MaskHoles { path: String, holes: usize },
}

/// An outline in the object plane, metres, and where each vertex came from.
#[derive(Debug, Clone)]
pub struct Outline {
    /// The target's name: the file's stem or the built-in name.
    pub name: String,
    /// The file as shown in messages.
    pub path: String,
    pub points: Vec<[f64; 2]>,
    /// The file line of each vertex (1-based); for a mask, 0.
    pub lines: Vec<usize>,
    /// For a mask: the white regions other than the one traced.
    pub other_regions: usize,
}

impl Outline {
    /// Reads `spec`: `star`, `whale` (the shipped outlines), a polygon file
    /// (`.poly`, `.txt`), or a mask (`.png`, with `mask_size_m` its physical
    /// width and height). Runs [`Outline::check_shape`].
    pub fn read(spec: &str, mask_size_m: Option<(f64, f64)>) -> Result<Self, OutlineError> {
        let path = Path::new(spec);
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
            let (w, h) = mask_size_m.ok_or_else(|| OutlineError::MaskSize { path: spec.into() })?;
            return Self::from_mask(path, w, h);
        }
        let (text, shown, name) = match crate::shipped::builtin_name(path) {
            Some(n @ ("star" | "whale")) => {
                let p = format!("scenes/targets/{n}.poly");
                (crate::shipped::file(&p).expect("shipped target").to_string(), p, n.to_string())
            }
            Some(other) => return Err(TargetError::Unknown(other.into()).into()),
            None => {
                let text =
                    std::fs::read_to_string(path).map_err(|source| PolyFileError::Io { path: path.display().to_string(), source })?;
                let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                (text, path.display().to_string(), stem)
            }
        };
        Self::parse(&text, &shown, &name)
    }

    /// Parses polygon-file text (`path` names it in errors) and checks it.
    pub fn parse(text: &str, path: &str, name: &str) -> Result<Self, OutlineError> {
        let points = polyfile::parse_xy(text, path)?;
        // The same rule as `parse_xy` for which lines hold a vertex.
        let lines: Vec<usize> =
            text.lines().enumerate().filter(|(_, l)| !l.split('#').next().unwrap_or("").trim().is_empty()).map(|(n, _)| n + 1).collect();
        let mut o = Self { name: name.into(), path: path.into(), points, lines, other_regions: 0 };
        // A file that ends where it began is closed explicitly.
        if o.points.len() > 3 && o.points.first() == o.points.last() {
            o.points.pop();
            o.lines.pop();
        }
        o.check_shape()?;
        Ok(o)
    }

    /// The line of vertex `k`, for messages.
    fn line(&self, k: usize) -> usize {
        self.lines.get(k).copied().unwrap_or(0)
    }

    /// At least 3 vertices, no zero-length edge, closed (the closing edge no
    /// longer than 3 times every other edge, where there are 6 or more),
    /// no two edges crossing, a non-zero area.
    pub fn check_shape(&self) -> Result<(), OutlineError> {
        let p = &self.points;
        let n = p.len();
        let path = || self.path.clone();
        if n < 3 {
            return Err(OutlineError::TooFew { path: path(), n });
        }
        let len = |k: usize| {
            let (a, b) = (p[k], p[(k + 1) % n]);
            (b[0] - a[0]).hypot(b[1] - a[1])
        };
        for k in 0..n {
            if len(k) == 0.0 {
                let (i, j) = (k, (k + 1) % n);
                let (line, previous) = if j == 0 { (self.line(i), self.line(j)) } else { (self.line(j), self.line(i)) };
                return Err(OutlineError::Repeated { path: path(), line, previous });
            }
        }
        if n >= 6 && self.lines.iter().any(|&l| l > 0) {
            let longest = (0..n - 1).map(len).fold(0.0, f64::max);
            let gap = len(n - 1);
            if gap > 3.0 * longest {
                return Err(OutlineError::NotClosed {
                    path: path(),
                    first: self.line(0),
                    last: self.line(n - 1),
                    gap_m: gap,
                    times: gap / longest,
                });
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                if j == i + 1 || (i == 0 && j == n - 1) {
                    continue;
                }
                if segments_meet(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n]) {
                    return Err(OutlineError::Crossing {
                        path: path(),
                        a: self.line(i),
                        a_next: self.line((i + 1) % n),
                        b: self.line(j),
                        b_next: self.line((j + 1) % n),
                    });
                }
            }
        }
        let pts: Vec<Point2<f64>> = p.iter().map(|&[x, y]| Point2::new(x, y)).collect();
        let scale = p.iter().fold(0.0f64, |m, q| m.max(q[0].abs()).max(q[1].abs()));
        if !(signed_area(&pts).abs() > 1e-12 * scale * scale) {
            return Err(OutlineError::NoArea { path: path() });
        }
        Ok(())
    }

    /// The target of the outline (re-centred on its centroid, counter-clockwise).
    pub fn target(&self) -> Result<Target, OutlineError> {
        Ok(Target::from_polygon(&self.name, self.points.iter().map(|&[x, y]| Point2::new(x, y)).collect())?)
    }

    /// The outline turned by `angle` (radians) about its centroid, for a
    /// target whose major axis should lie along x.
    pub fn turned(&self, angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        let mut o = self.clone();
        o.points = self.points.iter().map(|&[x, y]| [c * x - s * y, s * x + c * y]).collect();
        o
    }

    /// The size checks at the desired view, before any work: the outline
    /// (re-centred on its centroid, as the target is) seen fronto-parallel at
    /// `depth_m` lies inside the image, and covers at least 50 pixels.
    /// `target` is [`Outline::target`]'s, whose vertices are in file order.
    pub fn check_size(&self, target: &Target, cam: &Intrinsics, depth_m: f64) -> Result<(), OutlineError> {
        let outline = target.polygon().unwrap_or(&[]);
        let (w, h) = (cam.width as f64, cam.height as f64);
        let mut worst: Option<(usize, f64)> = None;
        for (k, q) in outline.iter().enumerate() {
            let px = cam.to_pixel(NormalizedPoint::new(q.x / depth_m, q.y / depth_m));
            let out = (-0.5 - px.u).max(px.u - (w - 0.5)).max(-0.5 - px.v).max(px.v - (h - 0.5));
            if out > 0.0 && worst.is_none_or(|(_, o)| out > o) {
                worst = Some((k, out));
            }
        }
        let span = |i: usize| {
            let v = self.points.iter().map(|p| p[i]);
            v.clone().fold(f64::NEG_INFINITY, f64::max) - v.fold(f64::INFINITY, f64::min)
        };
        if let Some((k, out)) = worst {
            let k = self.file_index(target, k);
            return Err(OutlineError::TooLarge {
                path: self.path.clone(),
                line: self.line(k),
                x: self.points[k][0],
                y: self.points[k][1],
                outside_px: out,
                depth_m,
                view_w_m: w / cam.px * depth_m,
                view_h_m: h / cam.py * depth_m,
                span_w_m: span(0),
                span_h_m: span(1),
            });
        }
        let area_px = target.area_m2() / (depth_m * depth_m) * cam.px * cam.py;
        if !(area_px >= 50.0) {
            return Err(OutlineError::TooSmall { path: self.path.clone(), area_px, depth_m, span_w_m: span(0), span_h_m: span(1) });
        }
        Ok(())
    }

    /// The index in the file of the target's vertex `k`: the target keeps the
    /// file's order, or reverses it to turn counter-clockwise.
    pub fn file_index(&self, target: &Target, k: usize) -> usize {
        let n = self.points.len();
        let pts: Vec<Point2<f64>> = self.points.iter().map(|&[x, y]| Point2::new(x, y)).collect();
        let reversed = target.polygon().map(|o| o.len()) == Some(n) && signed_area(&pts) < 0.0;
        if reversed { n - 1 - k } else { k.min(n.saturating_sub(1)) }
    }

    /// The boundary of a mask's white region (> 127), traced along the pixel
    /// edges and simplified to within 0.35 px (Douglas-Peucker), in metres:
    /// the mask covers `width_m` x `height_m` centred on the origin, x right
    /// and y down. The largest region is traced; a region touching the border
    /// or with holes is refused.
    pub fn from_mask(path: &Path, width_m: f64, height_m: f64) -> Result<Self, OutlineError> {
        let shown = path.display().to_string();
        let t = Target::from_mask_png(path, width_m, height_m)?;
        let moment_servo_core::target::Shape::Mask(m) = &t.shape else { unreachable!("a mask target") };
        let (w, h) = (m.image.width(), m.image.height());
        let white = |u: i64, v: i64| u >= 0 && v >= 0 && u < w as i64 && v < h as i64 && m.image.get_pixel(u as u32, v as u32).0[0] > 127;
        for v in 0..h {
            for u in 0..w {
                if (u == 0 || v == 0 || u == w - 1 || v == h - 1) && white(u as i64, v as i64) {
                    return Err(OutlineError::MaskOpen { path: shown, u, v });
                }
            }
        }
        let loops = trace_loops(w as i64, h as i64, &white);
        // Outer boundaries have a negative shoelace area in (u, v down)
        // terms (see `trace_loops`), holes a positive one: `area` is > 0 for
        // outer boundaries.
        let area = |l: &[[i64; 2]]| {
            let n = l.len();
            -(0..n).map(|k| (l[k][0] * l[(k + 1) % n][1] - l[(k + 1) % n][0] * l[k][1]) as f64).sum::<f64>() / 2.0
        };
        let holes = loops.iter().filter(|l| area(l) < 0.0).count();
        if holes > 0 {
            return Err(OutlineError::MaskHoles { path: shown, holes });
        }
        let outer: Vec<&Vec<[i64; 2]>> = loops.iter().filter(|l| area(l) > 0.0).collect();
        let best = outer.iter().max_by(|a, b| area(a).total_cmp(&area(b))).expect("a white pixel gives a loop");
        let corners: Vec<[f64; 2]> = best.iter().map(|c| [c[0] as f64, c[1] as f64]).collect();
        let simple = simplify_closed(&corners, 0.35);
        let (sx, sy) = (width_m / w as f64, height_m / h as f64);
        let points: Vec<[f64; 2]> = simple.iter().map(|c| [c[0] * sx - width_m / 2.0, c[1] * sy - height_m / 2.0]).collect();
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let n = points.len();
        let o = Self { name, path: shown, points, lines: vec![0; n], other_regions: outer.len() - 1 };
        o.check_shape()?;
        Ok(o)
    }
}

/// Whether the closed segments ab and cd share a point (crossing, touching
/// or overlapping).
fn segments_meet(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let cross = |o: [f64; 2], p: [f64; 2], q: [f64; 2]| (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]);
    let on = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0]) && r[0] <= p[0].max(q[0]) && r[1] >= p[1].min(q[1]) && r[1] <= p[1].max(q[1])
    };
    let (d1, d2, d3, d4) = (cross(c, d, a), cross(c, d, b), cross(a, b, c), cross(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    (d1 == 0.0 && on(c, d, a)) || (d2 == 0.0 && on(c, d, b)) || (d3 == 0.0 && on(a, b, c)) || (d4 == 0.0 && on(a, b, d))
}

/// The closed loops of pixel-corner points that separate white pixels from
/// black ones (a pixel (u, v) has corners (u, v) .. (u + 1, v + 1)). Each
/// edge keeps white on one side, so outer boundaries and holes turn
/// opposite ways; where two white pixels touch only at a corner, the loops
/// keep them apart.
fn trace_loops(w: i64, h: i64, white: &dyn Fn(i64, i64) -> bool) -> Vec<Vec<[i64; 2]>> {
    use std::collections::HashMap;
    // Directed edges from corner to corner: around a lone white pixel
    // (u + 1, v) -> (u, v) -> (u, v + 1) -> (u + 1, v + 1), a negative
    // shoelace area in (u, v down) terms.
    let mut next: HashMap<[i64; 2], Vec<[i64; 2]>> = HashMap::new();
    for v in 0..h {
        for u in 0..w {
            if !white(u, v) {
                continue;
            }
            if !white(u, v - 1) {
                next.entry([u + 1, v]).or_default().push([u, v]);
            }
            if !white(u, v + 1) {
                next.entry([u, v + 1]).or_default().push([u + 1, v + 1]);
            }
            if !white(u - 1, v) {
                next.entry([u, v]).or_default().push([u, v + 1]);
            }
            if !white(u + 1, v) {
                next.entry([u + 1, v + 1]).or_default().push([u + 1, v]);
            }
        }
    }
    let mut starts: Vec<[i64; 2]> = next.keys().copied().collect();
    starts.sort();
    let mut loops = Vec::new();
    for s in starts {
        while next.get(&s).is_some_and(|v| !v.is_empty()) {
            let mut l = vec![s];
            let mut at = s;
            let mut dir_in = [0i64, 0];
            loop {
                let outs = next.get_mut(&at).expect("every corner on a loop has an edge out");
                // At a corner shared by two diagonal pixels, turn so as to keep
                // the regions apart (the sharpest turn to the white side).
                let k = if outs.len() > 1 {
                    let turn = |o: &[i64; 2]| {
                        let d = [o[0] - at[0], o[1] - at[1]];
                        dir_in[0] * d[1] - dir_in[1] * d[0]
                    };
                    (0..outs.len()).min_by_key(|&k| turn(&outs[k])).unwrap_or(0)
                } else {
                    0
                };
                let to = outs.swap_remove(k);
                dir_in = [to[0] - at[0], to[1] - at[1]];
                at = to;
                if at == s {
                    break;
                }
                l.push(at);
            }
            // Drop the collinear corners.
            let n = l.len();
            let kept: Vec<[i64; 2]> = (0..n)
                .filter(|&k| {
                    let (a, b, c) = (l[(k + n - 1) % n], l[k], l[(k + 1) % n]);
                    (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) != 0
                })
                .map(|k| l[k])
                .collect();
            loops.push(kept);
        }
    }
    loops
}

/// Douglas-Peucker simplification of a closed polygon to within `tol`:
/// split at the vertex farthest from the first, simplify each half.
fn simplify_closed(p: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    if p.len() <= 4 {
        return p.to_vec();
    }
    let d2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let far = (1..p.len()).max_by(|&i, &j| d2(p[0], p[i]).total_cmp(&d2(p[0], p[j]))).unwrap_or(1);
    let mut first: Vec<[f64; 2]> = p[..=far].to_vec();
    let mut second: Vec<[f64; 2]> = p[far..].to_vec();
    second.push(p[0]);
    first = dp(&first, tol);
    second = dp(&second, tol);
    first.pop();
    second.pop();
    first.extend(second);
    first
}

fn dp(p: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    let (a, b) = (p[0], p[p.len() - 1]);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let norm = dx.hypot(dy).max(1e-300);
    let dist = |q: [f64; 2]| ((q[0] - a[0]) * dy - (q[1] - a[1]) * dx).abs() / norm;
    let (k, d) = (1..p.len() - 1).map(|k| (k, dist(p[k]))).fold((0, -1.0), |m, x| if x.1 > m.1 { x } else { m });
    if p.len() <= 2 || d <= tol {
        return vec![a, b];
    }
    let mut left = dp(&p[..=k], tol);
    let right = dp(&p[k..], tol);
    left.pop();
    left.extend(right);
    left
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The traced boundary of a pixel region encloses exactly its pixels, an
    /// outer boundary turns the way `from_mask` expects, a hole the other
    /// way, and simplification keeps the corners of a staircase-free shape.
    #[test]
    fn traced_boundaries_enclose_the_pixels() {
        // An L of 5 x 3 + 2 x 4 pixels.
        let white = |u: i64, v: i64| (1..6).contains(&u) && (1..4).contains(&v) || (1..3).contains(&u) && (4..8).contains(&v);
        let loops = trace_loops(8, 10, &white);
        assert_eq!(loops.len(), 1);
        let l = &loops[0];
        let shoelace = |l: &[[i64; 2]]| {
            let n = l.len();
            (0..n).map(|k| (l[k][0] * l[(k + 1) % n][1] - l[(k + 1) % n][0] * l[k][1]) as f64).sum::<f64>() / 2.0
        };
        assert_eq!(-shoelace(l), 23.0);
        assert_eq!(l.len(), 6, "{l:?}");
        let pts: Vec<[f64; 2]> = l.iter().map(|c| [c[0] as f64, c[1] as f64]).collect();
        assert_eq!(simplify_closed(&pts, 0.35).len(), 6);
        // A ring: one outer boundary and one hole.
        let ring = |u: i64, v: i64| (1..6).contains(&u) && (1..6).contains(&v) && !(u == 3 && v == 3);
        let loops = trace_loops(7, 7, &ring);
        let mut areas: Vec<f64> = loops.iter().map(|l| -shoelace(l)).collect();
        areas.sort_by(f64::total_cmp);
        assert_eq!(areas, vec![-1.0, 25.0]);
    }
}
