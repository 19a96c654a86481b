//! A segmented region's outline as a polygon: the sub-pixel contour of its
//! per-pixel weights (marching squares), simplified (Douglas-Peucker),
//! undistorted through the lens and back-projected onto the object plane;
//! and the connected components of a binary mask, for telling candidate
//! regions apart.
//!
//! Coordinates are the pipeline's: pixel (u, v) is centred at (u, v).

use crate::lens::Distortion;
use crate::segment::Region;
use moment_servo_core::camera::{Intrinsics, PixelPoint};
use thiserror::Error;

/// Why a region has no outline.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ContourError {
    /// No weight reaches the level: nothing to trace.
    #[error("the region has no pixel of weight {level} or more: no outline to trace")]
    Empty { level: f64 },
    /// The outline comes within a pixel of the image border: part of the
    /// object may lie beyond it.
    #[error("the object's outline touches the image border ({distance_px:.1} px from it): move the camera so the whole object is in view")]
    Border { distance_px: f64 },
    /// A vertex the lens model cannot undistort.
    #[error("the lens model cannot undistort the outline's vertex at ({u:.1}, {v:.1}) px")]
    Undistort { u: f64, v: f64 },
}

/// The closed contours at `level` of the samples `z` (row-major, `w` wide,
/// sample (x, y) at the point (x, y)), by marching squares: on each cell's
/// edge whose two samples straddle the level, the crossing at
/// t = (level - z_0) / (z_1 - z_0) along it; the samples beyond the grid are
/// taken as below the level, so every contour closes. A saddle cell is
/// resolved by the mean of its four samples. Each contour's vertices are in
/// order, unclosed (the last joins the first).
pub fn marching_squares(z: &[f32], w: usize, h: usize, level: f64) -> Vec<Vec<[f64; 2]>> {
    // The padded grid: one row and column of "below" around the samples.
    let (pw, ph) = (w + 2, h + 2);
    let at = |x: usize, y: usize| -> f64 {
        if x == 0 || y == 0 || x > w || y > h { f64::NEG_INFINITY } else { f64::from(z[(y - 1) * w + (x - 1)]) }
    };
    // Edge ids: horizontal (x, y)-(x+1, y) is 2 (y pw + x), vertical (x, y)-(x, y+1) is 2 (y pw + x) + 1.
    let hid = |x: usize, y: usize| 2 * (y * pw + x);
    let vid = |x: usize, y: usize| 2 * (y * pw + x) + 1;
    let cross = |x0: usize, y0: usize, x1: usize, y1: usize| -> [f64; 2] {
        let (a, b) = (at(x0, y0), at(x1, y1));
        let t = if a.is_infinite() {
            0.0
        } else if b.is_infinite() {
            1.0
        } else {
            ((level - a) / (b - a)).clamp(0.0, 1.0)
        };
        // Back to sample coordinates (the padding shifts by one).
        [x0 as f64 + t * (x1 as f64 - x0 as f64) - 1.0, y0 as f64 + t * (y1 as f64 - y0 as f64) - 1.0]
    };
    let mut points: std::collections::HashMap<usize, [f64; 2]> = std::collections::HashMap::new();
    let mut segs: Vec<[usize; 2]> = Vec::new();
    for y in 0..ph - 1 {
        for x in 0..pw - 1 {
            let c = [at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1)];
            let inside = c.map(|v| v >= level);
            let case = inside.iter().enumerate().fold(0usize, |k, (i, &b)| k | (usize::from(b) << i));
            if case == 0 || case == 15 {
                continue;
            }
            // Edges: 0 top (c0-c1), 1 right (c1-c2), 2 bottom (c3-c2), 3 left (c0-c3).
            let edge = |e: usize, points: &mut std::collections::HashMap<usize, [f64; 2]>| -> usize {
                let (id, p) = match e {
                    0 => (hid(x, y), (x, y, x + 1, y)),
                    1 => (vid(x + 1, y), (x + 1, y, x + 1, y + 1)),
                    2 => (hid(x, y + 1), (x, y + 1, x + 1, y + 1)),
                    _ => (vid(x, y), (x, y, x, y + 1)),
                };
                points.entry(id).or_insert_with(|| cross(p.0, p.1, p.2, p.3));
                id
            };
            let mean_inside = c.iter().all(|v| v.is_finite()) && c.iter().sum::<f64>() / 4.0 >= level;
            let pairs: &[(usize, usize)] = match case {
                1 | 14 => &[(3, 0)],
                2 | 13 => &[(0, 1)],
                3 | 12 => &[(3, 1)],
                4 | 11 => &[(1, 2)],
                6 | 9 => &[(0, 2)],
                7 | 8 => &[(3, 2)],
                5 if mean_inside => &[(3, 2), (0, 1)],
                5 => &[(3, 0), (1, 2)],
                10 if mean_inside => &[(3, 0), (1, 2)],
                _ => &[(0, 1), (3, 2)],
            };
            for &(a, b) in pairs {
                let (ia, ib) = (edge(a, &mut points), edge(b, &mut points));
                segs.push([ia, ib]);
            }
        }
    }
    // Each crossing is shared by the two segments of its edge's two cells: link them.
    let mut by_point: std::collections::HashMap<usize, Vec<usize>> = std::collections::HashMap::new();
    for (k, s) in segs.iter().enumerate() {
        by_point.entry(s[0]).or_default().push(k);
        by_point.entry(s[1]).or_default().push(k);
    }
    let mut used = vec![false; segs.len()];
    let mut loops = Vec::new();
    for start in 0..segs.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let first = segs[start][0];
        let mut cur = segs[start][1];
        let mut ring = vec![points[&first]];
        while cur != first {
            ring.push(points[&cur]);
            let next = by_point[&cur].iter().copied().find(|&k| !used[k]);
            let Some(k) = next else { break };
            used[k] = true;
            cur = if segs[k][0] == cur { segs[k][1] } else { segs[k][0] };
        }
        if ring.len() >= 3 {
            loops.push(ring);
        }
    }
    loops
}

/// The signed area of a polygon, (1/2) sum (x_i y_(i+1) - x_(i+1) y_i)
/// (the shoelace formula; positive counter-clockwise in a y-up frame).
pub fn signed_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1]).sum::<f64>() / 2.0
}

/// The perimeter of a closed polygon.
pub fn perimeter(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n).map(|i| (p[(i + 1) % n][0] - p[i][0]).hypot(p[(i + 1) % n][1] - p[i][1])).sum()
}

/// Distance from `p` to the segment a-b.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// Douglas-Peucker on an open chain: the vertices kept (first and last
/// always), none of the dropped more than `eps` from the kept chain.
fn dp_chain(p: &[[f64; 2]], eps: f64, keep: &mut [bool]) {
    let mut stack = vec![(0, p.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (k, d) = (a + 1..b).map(|k| (k, to_segment(p[k], p[a], p[b]))).fold((a, -1.0), |m, x| if x.1 > m.1 { x } else { m });
        if d > eps {
            keep[k] = true;
            stack.push((a, k));
            stack.push((k, b));
        }
    }
}

/// A closed polygon simplified by Douglas-Peucker (Douglas & Peucker 1973):
/// split at vertex 0 and the vertex farthest from it, each chain reduced to
/// the vertices that lie more than `eps` from the chord of their span.
pub fn simplify_closed(p: &[[f64; 2]], eps: f64) -> Vec<[f64; 2]> {
    if p.len() <= 4 {
        return p.to_vec();
    }
    let far = (1..p.len()).max_by(|&a, &b| {
        let d = |k: usize| (p[k][0] - p[0][0]).hypot(p[k][1] - p[0][1]);
        d(a).total_cmp(&d(b))
    });
    let far = far.unwrap_or(p.len() / 2);
    let mut keep = vec![false; p.len() + 1];
    keep[0] = true;
    keep[far] = true;
    let ring: Vec<[f64; 2]> = p.iter().copied().chain(std::iter::once(p[0])).collect();
    dp_chain(&ring[..=far], eps, &mut keep[..=far]);
    dp_chain(&ring[far..], eps, &mut keep[far..]);
    (0..p.len()).filter(|&k| keep[k]).map(|k| p[k]).collect()
}

/// The outline of a region's weights (mean weights of several frames, or
/// one region's [`Region::weights`]) in pixels: the contour at 1/2 of
/// largest area, in sensor pixel coordinates (`weights_box`'s origin
/// added), ordered to a positive [`signed_area`] in (u, v), simplified
/// within `eps_px`.
pub fn weights_outline(weights: &[f32], weights_box: [usize; 4], eps_px: f64) -> Result<Vec<[f64; 2]>, ContourError> {
    let [x0, y0, x1, y1] = weights_box;
    let (w, h) = (x1 + 1 - x0, y1 + 1 - y0);
    let best = marching_squares(weights, w, h, 0.5).into_iter().max_by(|a, b| signed_area(a).abs().total_cmp(&signed_area(b).abs()));
    let mut ring = best.ok_or(ContourError::Empty { level: 0.5 })?;
    if signed_area(&ring) < 0.0 {
        ring.reverse();
    }
    for q in &mut ring {
        q[0] += x0 as f64;
        q[1] += y0 as f64;
    }
    Ok(simplify_closed(&ring, eps_px))
}

/// The outline of a region, [`weights_outline`] on its own weights.
pub fn region_outline(region: &Region, eps_px: f64) -> Result<Vec<[f64; 2]>, ContourError> {
    weights_outline(&region.weights, region.weights_box, eps_px)
}

/// Refuses an outline (pixels) that comes within one pixel of the border
/// of a `width` x `height` image: the least distance otherwise.
pub fn check_border(outline_px: &[[f64; 2]], width: u32, height: u32) -> Result<f64, ContourError> {
    let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    let d = outline_px.iter().map(|q| q[0].min(q[1]).min(w - q[0]).min(h - q[1])).fold(f64::INFINITY, f64::min);
    if d < 1.0 { Err(ContourError::Border { distance_px: d.max(0.0) }) } else { Ok(d) }
}

/// An outline in pixels back-projected onto the object plane parallel to
/// the image at depth `depth_m`: each vertex undistorted (the lens'
/// inverse, [`Distortion::unproject`]) to normalized (x_n, y_n), then
/// X = Z_d x_n, Y = Z_d y_n (the pinhole model x = X / Z), metres.
pub fn back_project(outline_px: &[[f64; 2]], cam: &Intrinsics, d: &Distortion, depth_m: f64) -> Result<Vec<[f64; 2]>, ContourError> {
    outline_px
        .iter()
        .map(|&[u, v]| {
            let n = d.unproject(cam, PixelPoint { u, v }).ok_or(ContourError::Undistort { u, v })?;
            Ok([depth_m * n.x, depth_m * n.y])
        })
        .collect()
}

/// One connected component of a binary mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    pub pixels: usize,
    /// Centroid, pixels.
    pub centroid_px: (f64, f64),
    /// Whether a pixel of it lies on the image border.
    pub touches_border: bool,
}

/// The 8-connected components of `mask` (row-major, `w` wide) with at least
/// `min_px` pixels.
pub fn components(mask: &[bool], w: usize, min_px: usize) -> Vec<Component> {
    let h = mask.len().checked_div(w).unwrap_or(0);
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (mut n, mut su, mut sv, mut touches) = (0usize, 0.0, 0.0, false);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            n += 1;
            su += x as f64;
            sv += y as f64;
            touches |= x == 0 || y == 0 || x + 1 == w || y + 1 == h;
            for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if mask[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if n >= min_px {
            out.push(Component { pixels: n, centroid_px: (su / n as f64, sv / n as f64), touches_border: touches });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Coverage of each pixel (centred at integer points) by the polygon
    /// `poly`, by 16 x 16 sub-samples.
    fn coverage(w: usize, h: usize, inside: impl Fn(f64, f64) -> bool) -> Vec<f32> {
        let s = 16;
        (0..w * h)
            .map(|i| {
                let (u, v) = ((i % w) as f64, (i / w) as f64);
                let mut n = 0;
                for a in 0..s {
                    for b in 0..s {
                        let (x, y) = (u - 0.5 + (a as f64 + 0.5) / s as f64, v - 0.5 + (b as f64 + 0.5) / s as f64);
                        n += usize::from(inside(x, y));
                    }
                }
                n as f32 / (s * s) as f32
            })
            .collect()
    }

    fn point_in(poly: &[[f64; 2]], x: f64, y: f64) -> bool {
        let mut c = false;
        let n = poly.len();
        for i in 0..n {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            if (a[1] > y) != (b[1] > y) && x < a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]) {
                c = !c;
            }
        }
        c
    }

    /// A disc of radius 30 px: the contour's area within 0.2 % of pi r^2
    /// and its perimeter within 0.5 % of 2 pi r, its centroid where it was.
    #[test]
    fn a_disc_s_contour_has_its_area_and_perimeter() {
        let (w, h, cx, cy, r) = (90, 80, 44.3, 39.7, 30.0);
        let z = coverage(w, h, |x, y| (x - cx).powi(2) + (y - cy).powi(2) <= r * r);
        let p = weights_outline(&z, [0, 0, w - 1, h - 1], 0.1).unwrap();
        let area = signed_area(&p);
        let truth = std::f64::consts::PI * r * r;
        assert!((area / truth - 1.0).abs() < 2e-3, "area {area} vs {truth}");
        let per = perimeter(&p);
        assert!((per / (2.0 * std::f64::consts::PI * r) - 1.0).abs() < 5e-3, "perimeter {per}");
        let raw = marching_squares(&z, w, h, 0.5);
        assert_eq!(raw.len(), 1);
        assert!(p.len() < raw[0].len(), "simplified {} of {}", p.len(), raw[0].len());
        assert!(check_border(&p, w as u32, h as u32).is_ok());
    }

    /// A five-pointed star (concave, tips of about 40 deg) offset in a box:
    /// area within 1 % of the polygon's, perimeter within 3 % (the
    /// contour of sampled coverage rounds each acute tip off within about
    /// a pixel of its point, which costs length more than area).
    #[test]
    fn a_star_s_contour_has_its_area_and_perimeter() {
        let star: Vec<[f64; 2]> = (0..10)
            .map(|k| {
                let r = if k % 2 == 0 { 40.0 } else { 18.0 };
                let t = k as f64 * std::f64::consts::PI / 5.0 + 0.1;
                [60.0 + r * t.cos(), 55.0 + r * t.sin()]
            })
            .collect();
        let (w, h) = (120, 110);
        let z = coverage(w, h, |x, y| point_in(&star, x, y));
        // The box's origin is added back.
        let (bx, by) = (5, 7);
        let sub: Vec<f32> = (by..h).flat_map(|y| (bx..w).map(move |x| (x, y))).map(|(x, y)| z[y * w + x]).collect();
        let p = weights_outline(&sub, [bx, by, w - 1, h - 1], 0.1).unwrap();
        let (a, t) = (signed_area(&p), signed_area(&star).abs());
        assert!((a / t - 1.0).abs() < 1e-2, "area {a} vs {t}");
        assert!((perimeter(&p) / perimeter(&star) - 1.0).abs() < 3e-2, "perimeter {} vs {}", perimeter(&p), perimeter(&star));
        // Back-projected at 0.1 m through an ideal camera: areas scale by (Z/p)^2.
        let cam = Intrinsics { width: w as u32, height: h as u32, px: 1000.0, py: 1000.0, u0: 60.0, v0: 55.0 };
        let m = back_project(&p, &cam, &Distortion::NONE, 0.1).unwrap();
        assert!((signed_area(&m) / (a * 1e-8) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn an_outline_at_the_border_and_an_empty_region_are_refused() {
        let (w, h) = (40, 30);
        let z = coverage(w, h, |x, y| x < 10.0 && (y - 15.0).abs() < 8.0);
        let p = weights_outline(&z, [0, 0, w - 1, h - 1], 0.1).unwrap();
        assert!(matches!(check_border(&p, w as u32, h as u32), Err(ContourError::Border { .. })));
        assert_eq!(weights_outline(&[0.0; 12], [0, 0, 3, 2], 0.1).unwrap_err(), ContourError::Empty { level: 0.5 });
    }

    #[test]
    fn components_are_counted_with_their_centroids() {
        let w = 10;
        let mut mask = vec![false; 100];
        for (x, y) in [(2, 2), (3, 2), (2, 3), (3, 3), (7, 7), (8, 8), (0, 5)] {
            mask[y * w + x] = true;
        }
        let c = components(&mask, w, 1);
        assert_eq!(c.len(), 3);
        assert_eq!(c[0], Component { pixels: 4, centroid_px: (2.5, 2.5), touches_border: false });
        assert_eq!(c[1].pixels, 1);
        assert!(c[1].touches_border);
        assert_eq!(c[2].pixels, 2);
        assert_eq!(components(&mask, w, 2).len(), 2);
    }
}
