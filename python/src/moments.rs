//! Moments, invariants and interaction matrices: `Camera`, `Region`, and the
//! functions on them.
use moment_servo_vision::{Density, FrameView, ImageMoments};

use crate::arrays::{self, matrix, vector};
use crate::errors::{bad, value};
use moment_servo_core::camera::{DEFAULT_FOCAL_M, Intrinsics, JAI_CM030_PIXEL_M};
use moment_servo_core::control::{paper_features, paper_interaction, tahri};
use moment_servo_core::moments::interaction::{self, Row};
use moment_servo_core::moments::{CentralMoments, Invariants, MomentError, Moments, triangle_index};
use moment_servo_core::source::{ExactCamera, MomentSource};
use moment_servo_core::target::{Target, image_polygon};
use moment_servo_workbench::inspect::Report;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// Highest moment order accepted (the arrays grow as order^2).
pub const MAX_ORDER: usize = 32;

fn check_order(order: usize) -> PyResult<()> {
    if order > MAX_ORDER {
        return Err(bad(format!("order must be at most {MAX_ORDER}, got {order}")));
    }
    Ok(())
}

/// Pinhole intrinsics without distortion: x = (u - u0) / px,
/// y = (v - v0) / py, pixel (u, v) the square [u - 1/2, u + 1/2] x
/// [v - 1/2, v + 1/2] (ViSP's convention).
///
/// `Camera()` is the JAI CM-030 GE (656 x 494 pixels of 7.4 um) with an 8 mm
/// lens, px = py = 8 mm / 7.4 um = 1081.08 px, the principal point at the
/// image centre ((width - 1) / 2, (height - 1) / 2); any field given replaces
/// its default.
#[pyclass(frozen, module = "moment_servo")]
pub struct Camera {
    pub inner: Intrinsics,
}

#[pymethods]
impl Camera {
    #[new]
    #[pyo3(signature = (width = 656, height = 494, px = None, py = None, u0 = None, v0 = None))]
    fn new(width: u32, height: u32, px: Option<f64>, py: Option<f64>, u0: Option<f64>, v0: Option<f64>) -> PyResult<Self> {
        let d = Intrinsics::from_sensor(width, height, JAI_CM030_PIXEL_M, DEFAULT_FOCAL_M);
        let inner =
            Intrinsics { width, height, px: px.unwrap_or(d.px), py: py.unwrap_or(d.py), u0: u0.unwrap_or(d.u0), v0: v0.unwrap_or(d.v0) };
        inner.validate().map_err(value)?;
        Ok(Self { inner })
    }

    /// Reads intrinsics from a TOML file with the fields width, height, px,
    /// py, u0, v0 (the command line's `--camera` files).
    #[staticmethod]
    fn from_toml(path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: Intrinsics::from_toml_file(&path).map_err(value)? })
    }

    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }
    /// Focal length over pixel width, f / l_x, pixels.
    #[getter]
    fn px(&self) -> f64 {
        self.inner.px
    }
    /// Focal length over pixel height, f / l_y, pixels.
    #[getter]
    fn py(&self) -> f64 {
        self.inner.py
    }
    /// Principal point, column, pixels.
    #[getter]
    fn u0(&self) -> f64 {
        self.inner.u0
    }
    /// Principal point, row, pixels.
    #[getter]
    fn v0(&self) -> f64 {
        self.inner.v0
    }

    /// Normalized coordinates of pixel points: x = (u - u0) / px,
    /// y = (v - v0) / py, for an (N, 2) array of (u, v).
    fn normalize<'py>(&self, py: Python<'py>, uv: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p = arrays::points(uv, "uv")?;
        let c = &self.inner;
        let out: Vec<f64> = p.iter().flat_map(|[u, v]| [(u - c.u0) / c.px, (v - c.v0) / c.py]).collect();
        matrix(py, p.len(), 2, out)
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!("Camera(width={}, height={}, px={:?}, py={:?}, u0={:?}, v0={:?})", c.width, c.height, c.px, c.py, c.u0, c.v0)
    }
}

/// The camera of an image of `width` x `height` pixels: `camera` (its size
/// must be the image's), or the default camera with the principal point at
/// the image centre, as `moment-servo inspect --image` does.
pub fn camera_for(camera: Option<&Camera>, width: usize, height: usize) -> PyResult<Intrinsics> {
    match camera {
        Some(c) => {
            if (c.inner.width as usize, c.inner.height as usize) != (width, height) {
                return Err(bad(format!("image is {width} x {height} but camera is {} x {}", c.inner.width, c.inner.height)));
            }
            Ok(c.inner)
        }
        None => {
            let (w, h) =
                (u32::try_from(width).map_err(|_| bad("image too wide"))?, u32::try_from(height).map_err(|_| bad("image too high"))?);
            Ok(Intrinsics { width: w, height: h, u0: (w as f64 - 1.0) / 2.0, v0: (h as f64 - 1.0) / 2.0, ..Intrinsics::default() })
        }
    }
}

/// `binary` (a pixel is the object, density 1, when its value > threshold)
/// or `grey` (density value / 255).
pub fn density(name: &str, threshold: u8) -> PyResult<Density> {
    match name {
        "binary" => Ok(Density::Binary { threshold }),
        "grey" | "gray" => Ok(Density::Grey),
        d => Err(bad(format!("density must be \"binary\" or \"grey\", got \"{d}\""))),
    }
}

/// Raw moments of an 8-bit image (the vision crate's `Moments::from_image`).
pub fn image_moments(image: &Bound<'_, PyAny>, camera: Option<&Camera>, dens: Density, order: usize) -> PyResult<Moments> {
    check_order(order)?;
    let (w, h, pixels) = arrays::image(image)?;
    let cam = camera_for(camera, w, h)?;
    let view = FrameView::mono8(w, h, &pixels);
    image.py().detach(|| Moments::from_image(&view, &cam, dens, order)).map_err(value)
}

/// The (order + 1) x (order + 1) array a[i][j] = m_ij (zero above the order).
fn square<'py>(py: Python<'py>, order: usize, get: impl Fn(usize, usize) -> f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = order + 1;
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n - i {
            out[i * n + j] = get(i, j);
        }
    }
    matrix(py, n, n, out)
}

fn row6(r: Row) -> Vec<f64> {
    r.iter().copied().collect()
}

/// The moments of one region, raw m_ij and central mu_ij, with everything
/// the controller reads from them (Chaumette 2004; Tahri-Chaumette 2005).
/// Coordinates are normalized image coordinates, m_ij = ∬ x^i y^j dx dy.
///
/// Make one with `Region.from_polygon`, `Region.from_image` or
/// `Region.from_moments`.
#[pyclass(frozen, module = "moment_servo")]
pub struct Region {
    pub m: Moments,
    pub mu: CentralMoments,
}

impl Region {
    fn need(&self, order: usize) -> PyResult<()> {
        self.mu.require_order(order).map_err(value)
    }

    pub fn from_raw(m: Moments) -> PyResult<Self> {
        let mu = CentralMoments::from_raw(&m).map_err(value)?;
        Ok(Self { m, mu })
    }
}

#[pymethods]
impl Region {
    /// The region inside a simple polygon, exactly (Green's theorem): m_ij
    /// of the polygon, mu_ij of the polygon moved to its centroid (no
    /// cancellation far off-axis), as `moment-servo inspect --polygon`.
    /// `vertices` is an (N, 2) array in normalized image coordinates, either
    /// orientation, not closed.
    #[staticmethod]
    #[pyo3(signature = (vertices, order = 6))]
    fn from_polygon(vertices: &Bound<'_, PyAny>, order: usize) -> PyResult<Self> {
        check_order(order)?;
        let v = arrays::vertices(vertices)?;
        let m = Moments::from_polygon(&v, order).map_err(value)?;
        let mu = CentralMoments::from_polygon(&v, order).map_err(value)?;
        Ok(Self { m, mu })
    }

    /// The region of an 8-bit image (H, W): each pixel's square integrated
    /// exactly, m_ij = Σ w(u, v) ∫ x^i dx ∫ y^j dy, with w = 1 for pixels >
    /// `threshold` (`density="binary"`) or w = value / 255 (`"grey"`).
    /// `camera` defaults to the default camera centred on the image. Central
    /// moments by the binomial expansion, as `moment-servo inspect --image`.
    #[staticmethod]
    #[pyo3(signature = (image, camera = None, threshold = 127, density = "binary", order = 6))]
    fn from_image(
        image: &Bound<'_, PyAny>,
        camera: Option<PyRef<'_, Camera>>,
        threshold: u8,
        density: &str,
        order: usize,
    ) -> PyResult<Self> {
        let d = self::density(density, threshold)?;
        Self::from_raw(image_moments(image, camera.as_deref(), d, order)?)
    }

    /// The region of raw moments: an (n, n) array m[i][j] = m_ij, read for
    /// i + j <= n - 1 (the order); central moments by the binomial expansion
    /// mu_ij = Σ_k Σ_l C(i,k) C(j,l) (-x_g)^(i-k) (-y_g)^(j-l) m_kl.
    #[staticmethod]
    fn from_moments(m: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (shape, data) = arrays::f64_array(m, "m")?;
        let n = match shape.as_slice() {
            [a, b] if a == b && *a >= 1 => *a,
            s => return Err(bad(format!("m must be a square (order + 1, order + 1) array, got shape {s:?}"))),
        };
        check_order(n - 1)?;
        let order = n - 1;
        let mut tri = vec![0.0; (order + 1) * (order + 2) / 2];
        for i in 0..=order {
            for j in 0..=order - i {
                let v = data[i * n + j];
                if !v.is_finite() {
                    return Err(bad(format!("m[{i}][{j}] is not finite ({v})")));
                }
                tri[triangle_index(i, j)] = v;
            }
        }
        Self::from_raw(Moments::from_data(order, tri))
    }

    /// The highest order i + j stored.
    #[getter]
    fn order(&self) -> usize {
        self.m.order()
    }

    /// m[i][j] = m_ij, (order + 1) x (order + 1), zero above the order.
    #[getter]
    fn m<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        square(py, self.m.order(), |i, j| self.m.m(i, j))
    }

    /// mu[i][j] = mu_ij = ∬ (x - x_g)^i (y - y_g)^j dx dy, zero above the order.
    #[getter]
    fn mu<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        square(py, self.mu.order(), |i, j| self.mu.mu(i, j))
    }

    /// x_g = m10 / m00.
    #[getter]
    fn xg(&self) -> f64 {
        self.mu.xg()
    }

    /// y_g = m01 / m00.
    #[getter]
    fn yg(&self) -> f64 {
        self.mu.yg()
    }

    /// The area a = m00.
    #[getter]
    fn area(&self) -> f64 {
        self.mu.area()
    }

    /// e = sqrt((mu20 - mu02)^2 + 4 mu11^2) / (mu20 + mu02), in [0, 1].
    #[getter]
    fn eccentricity(&self) -> PyResult<f64> {
        self.need(2)?;
        Ok(self.mu.eccentricity())
    }

    /// alpha = 1/2 atan2(2 mu11, mu20 - mu02), radians in (-pi/2, pi/2];
    /// ValueError where the eccentricity is below 1e-3 (no principal axis).
    #[getter]
    fn alpha(&self) -> PyResult<f64> {
        self.need(2)?;
        self.mu.alpha().map_err(value)
    }

    /// I_1..I_15 of Tahri-Chaumette 2005 (ViSP's forms), shape (15,); needs order 5.
    #[getter]
    fn invariants<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(vector(py, Invariants::from_central(&self.mu).map_err(value)?.i.to_vec()))
    }

    /// c_1..c_10: c1 = I1/I2, c2 = I3/I4, c3 = I5/I6, c4 = I7/I6, c5 = I8/I6,
    /// c6 = I9/I6, c7 = I11/I10, c8 = I12/I10, c9 = I13/I15, c10 = I14/I15;
    /// shape (10,), NaN where 0/0; needs order 5.
    #[getter]
    fn c<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(vector(py, Invariants::from_central(&self.mu).map_err(value)?.c().to_vec()))
    }

    /// The interaction row of m_ij for the plane 1/Z = A x + B y + C
    /// (Chaumette 2004, eq. 10), in twist order (vx, vy, vz, wx, wy, wz);
    /// needs order i + j + 1.
    #[pyo3(signature = (i, j, plane = [0.0, 0.0, 1.0]))]
    fn l_m<'py>(&self, py: Python<'py>, i: usize, j: usize, plane: [f64; 3]) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = arrays::plane(plane)?;
        if i + j >= self.m.order() {
            return Err(value(MomentError::OrderTooLow { needed: i + j + 1, have: self.m.order() }));
        }
        Ok(vector(py, row6(interaction::l_m(&self.m, &p, i, j).map_err(value)?)))
    }

    /// The interaction row of mu_ij (Chaumette 2004, eq. 14); needs order
    /// max(i + j + 1, 2).
    #[pyo3(signature = (i, j, plane = [0.0, 0.0, 1.0]))]
    fn l_mu<'py>(&self, py: Python<'py>, i: usize, j: usize, plane: [f64; 3]) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = arrays::plane(plane)?;
        if i + j >= self.mu.order() {
            return Err(value(MomentError::OrderTooLow { needed: (i + j + 1).max(2), have: self.mu.order() }));
        }
        Ok(vector(py, row6(interaction::l_mu(&self.mu, &p, i, j).map_err(value)?)))
    }

    /// The interaction rows of x_g, y_g, a (Chaumette 2004, eqs. 18-19),
    /// alpha (eq. 27; `None` where alpha is ill-defined), I_1..I_15 and
    /// c_1..c_10 (by the chain rule through the invariants), for the plane
    /// 1/Z = A x + B y + C: a dict of arrays, keys `xg`, `yg`, `a`, `alpha`
    /// (6,), `I` (15, 6) and `c` (10, 6). Needs order 6.
    #[pyo3(signature = (plane = [0.0, 0.0, 1.0]))]
    fn interaction<'py>(&self, py: Python<'py>, plane: [f64; 3]) -> PyResult<Bound<'py, PyDict>> {
        let p = arrays::plane(plane)?;
        self.need(6)?;
        let (li, lc) = interaction::l_invariants(&self.mu, &p).map_err(value)?;
        let d = PyDict::new(py);
        d.set_item("xg", vector(py, row6(interaction::l_xg(&self.mu, &p).map_err(value)?)))?;
        d.set_item("yg", vector(py, row6(interaction::l_yg(&self.mu, &p).map_err(value)?)))?;
        d.set_item("a", vector(py, row6(interaction::l_area(&self.mu, &p))))?;
        let alpha = if self.mu.alpha().is_ok() { interaction::l_alpha(&self.mu, &p).ok() } else { None };
        d.set_item("alpha", alpha.map(|r| vector(py, row6(r))))?;
        d.set_item("I", matrix(py, 15, 6, li.iter().flat_map(|r| row6(*r)).collect())?)?;
        d.set_item("c", matrix(py, 10, 6, lc.iter().flat_map(|r| row6(*r)).collect())?)?;
        Ok(d)
    }

    /// The `moment-servo inspect --json` report of this region for the plane
    /// (the same numbers, as Python objects): m, mu (i + j <= 5), xg, yg, a,
    /// alpha, I, c and L. Needs order 6.
    #[pyo3(signature = (plane = [0.0, 0.0, 1.0]))]
    fn report<'py>(&self, py: Python<'py>, plane: [f64; 3]) -> PyResult<Bound<'py, PyAny>> {
        let p = arrays::plane(plane)?;
        self.need(6)?;
        let r = Report::from_parts(&self.m, &self.mu, &p).map_err(value)?;
        arrays::json(py, &serde_json::to_string(&r).map_err(value)?)
    }

    fn __repr__(&self) -> String {
        format!("Region(order={}, area={:?}, xg={:?}, yg={:?})", self.m.order(), self.mu.area(), self.mu.xg(), self.mu.yg())
    }
}

/// Exact raw moments of a polygon by Green's theorem (Steger 1996): with
/// d_k = x_k y_{k+1} - x_{k+1} y_k,
/// m_pq = 1 / ((p+q+2)(p+q+1) C(p+q, p)) Σ_k d_k Σ_i Σ_j C(i+j, i)
/// C(p+q-i-j, q-j) x_k^i x_{k+1}^(p-i) y_k^j y_{k+1}^(q-j).
///
/// `vertices`: an (N, 2) array in normalized image coordinates (N >= 3,
/// either orientation, not closed). Returns the (order + 1) x (order + 1)
/// array m[i][j] = m_ij, zero above the order.
#[pyfunction]
#[pyo3(signature = (vertices, order = 6))]
fn moments_polygon<'py>(py: Python<'py>, vertices: &Bound<'py, PyAny>, order: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    check_order(order)?;
    let v = arrays::vertices(vertices)?;
    let m = Moments::from_polygon(&v, order).map_err(value)?;
    square(py, order, |i, j| m.m(i, j))
}

/// Raw moments of an 8-bit image (H, W) in normalized coordinates, each
/// pixel's square integrated exactly: m_ij = Σ_(u,v) w(u, v)
/// ∫_(x_l(u))^(x_r(u)) x^i dx ∫_(y_t(v))^(y_b(v)) y^j dy, with w = 1 where
/// the value > `threshold` (`density="binary"`) or w = value / 255
/// (`"grey"`). `camera` defaults to the default camera with the principal
/// point at the image centre. Returns m[i][j] = m_ij as `moments_polygon`.
#[pyfunction]
#[pyo3(signature = (image, camera = None, threshold = 127, density = "binary", order = 6))]
fn moments_image<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    camera: Option<PyRef<'py, Camera>>,
    threshold: u8,
    density: &str,
    order: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let d = self::density(density, threshold)?;
    let m = image_moments(image, camera.as_deref(), d, order)?;
    square(py, order, |i, j| m.m(i, j))
}

/// Central moments mu[i][j] = mu_ij of raw moments m[i][j] (square array,
/// as `moments_polygon` returns) by the binomial expansion (Chaumette 2004,
/// eq. 13): mu_ij = Σ_(k<=i) Σ_(l<=j) C(i,k) C(j,l) (-x_g)^(i-k) (-y_g)^(j-l) m_kl.
#[pyfunction]
fn central_moments<'py>(py: Python<'py>, m: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let r = Region::from_moments(m)?;
    square(py, r.mu.order(), |i, j| r.mu.mu(i, j))
}

/// A target: `star`, `whale`, a polygon file (.poly, metres), or an (N, 2)
/// array of outline vertices in metres in the object plane.
pub fn target(spec: &Bound<'_, PyAny>) -> PyResult<Target> {
    if let Ok(name) = spec.extract::<String>() {
        return Target::by_name(&name).map_err(value);
    }
    if let Ok(path) = spec.extract::<PathBuf>() {
        return Target::by_name(&path.display().to_string()).map_err(value);
    }
    let pts = arrays::points(spec, "target")?;
    Target::from_polygon("polygon", pts.into_iter().map(|[x, y]| nalgebra::Point2::new(x, y)).collect()).map_err(value)
}

/// The camera given, or the default one (the JAI CM-030 GE, 8 mm lens).
pub fn camera_or_default(camera: Option<&Camera>) -> Intrinsics {
    camera.map_or_else(Intrinsics::default, |c| c.inner)
}

/// The target's outline seen by the camera at c_T_o (4 x 4, the target's
/// pose in the camera frame), projected x = X/Z, y = Y/Z and clipped to the
/// image rectangle: an (N, 2) array in normalized coordinates.
#[pyfunction]
#[pyo3(signature = (target, c_T_o, camera = None))]
#[allow(non_snake_case)]
fn project<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    c_T_o: &Bound<'py, PyAny>,
    camera: Option<PyRef<'py, Camera>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let t = self::target(target)?;
    let pose = arrays::pose(c_T_o, "c_T_o")?;
    let cam = camera_or_default(camera.as_deref());
    let poly = image_polygon(&t, &cam, &pose).map_err(value)?;
    matrix(py, poly.len(), 2, poly.iter().flat_map(|p| [p.x, p.y]).collect())
}

/// The analytic camera's raw moments of the target at c_T_o: the exact
/// moments of its projected outline clipped to the image (what `grid`,
/// `sweep` and `run` use with `renderer="exact"`), as m[i][j].
#[pyfunction]
#[pyo3(signature = (target, c_T_o, camera = None, order = 6))]
#[allow(non_snake_case)]
fn moments_exact<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    c_T_o: &Bound<'py, PyAny>,
    camera: Option<PyRef<'py, Camera>>,
    order: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    check_order(order)?;
    let t = self::target(target)?;
    let pose = arrays::pose(c_T_o, "c_T_o")?;
    let cam = camera_or_default(camera.as_deref());
    let m = ExactCamera { cam }.moments(&t, &pose, order).map_err(value)?;
    square(py, order, |i, j| m.m(i, j))
}

/// The paper's features s = [x_g, y_g, a, c_x beta, c_y gamma, alpha] of a
/// region and a tilt (beta, gamma) in radians (core
/// `control::paper_features`).
#[pyfunction]
#[pyo3(signature = (region, beta, gamma, cx = 1.0, cy = 1.0))]
fn features<'py>(
    py: Python<'py>,
    region: PyRef<'py, Region>,
    beta: f64,
    gamma: f64,
    cx: f64,
    cy: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    region.need(2)?;
    let s = paper_features(&region.mu, beta, gamma, cx, cy).map_err(value)?;
    Ok(vector(py, s.iter().copied().collect()))
}

/// The interaction matrix J (6 x 6) of the paper's features (its eq. 18)
/// for the plane 1/Z = A x + B y + C: rows L_xg, L_yg, L_a, L_alpha of
/// Chaumette 2004 and the exact tilt rows m_x = c_x beta, m_y = c_y gamma,
/// beta' = w_x + (w_y sin beta + w_z cos beta) tan gamma,
/// gamma' = w_y cos beta - w_z sin beta.
#[pyfunction]
#[pyo3(signature = (region, plane, beta, gamma, cx = 1.0, cy = 1.0))]
fn interaction_matrix<'py>(
    py: Python<'py>,
    region: PyRef<'py, Region>,
    plane: [f64; 3],
    beta: f64,
    gamma: f64,
    cx: f64,
    cy: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let p = arrays::plane(plane)?;
    region.need(3)?;
    let j = paper_interaction(&region.mu, &p, beta, gamma, cx, cy).map_err(value)?;
    matrix(py, 6, 6, (0..36).map(|k| j[(k / 6, k % 6)]).collect())
}

fn pair(p: (usize, usize)) -> PyResult<tahri::InvariantPair> {
    if !(1..=10).contains(&p.0) || !(1..=10).contains(&p.1) {
        return Err(bad(format!("the invariants are c1..c10: pair must hold two of 1..10, got {p:?}")));
    }
    Ok(tahri::InvariantPair(p.0, p.1))
}

/// The Tahri-Chaumette 2005 features s = [x_n, y_n, a_n, c_i, c_j, alpha],
/// a_n = Z* sqrt(a* / a), x_n = a_n x_g, y_n = a_n y_g (`pair` = (i, j)).
#[pyfunction]
#[pyo3(signature = (region, pair, a_star, z_star))]
fn tahri_features<'py>(
    py: Python<'py>,
    region: PyRef<'py, Region>,
    pair: (usize, usize),
    a_star: f64,
    z_star: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let pr = self::pair(pair)?;
    region.need(5)?;
    let s = tahri::features(&region.mu, pr, a_star, z_star).map_err(value)?;
    Ok(vector(py, s.iter().copied().collect()))
}

/// The interaction matrix of `tahri_features` for the plane, by the product
/// rule: L_an = -a_n / (2a) L_a, L_xn = a_n L_xg + x_g L_an,
/// L_yn = a_n L_yg + y_g L_an, and the rows of c_i, c_j and alpha.
#[pyfunction]
#[pyo3(signature = (region, plane, pair, a_star, z_star))]
fn tahri_interaction<'py>(
    py: Python<'py>,
    region: PyRef<'py, Region>,
    plane: [f64; 3],
    pair: (usize, usize),
    a_star: f64,
    z_star: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let p = arrays::plane(plane)?;
    let pr = self::pair(pair)?;
    region.need(6)?;
    let j = tahri::interaction(&region.mu, &p, pr, a_star, z_star).map_err(value)?;
    matrix(py, 6, 6, (0..36).map(|k| j[(k / 6, k % 6)]).collect())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Camera>()?;
    m.add_class::<Region>()?;
    m.add_function(wrap_pyfunction!(moments_polygon, m)?)?;
    m.add_function(wrap_pyfunction!(moments_image, m)?)?;
    m.add_function(wrap_pyfunction!(central_moments, m)?)?;
    m.add_function(wrap_pyfunction!(project, m)?)?;
    m.add_function(wrap_pyfunction!(moments_exact, m)?)?;
    m.add_function(wrap_pyfunction!(features, m)?)?;
    m.add_function(wrap_pyfunction!(interaction_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(tahri_features, m)?)?;
    m.add_function(wrap_pyfunction!(tahri_interaction, m)?)?;
    Ok(())
}
