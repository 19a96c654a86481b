//! numpy arrays in and out, with their shapes and values checked before
//! anything reaches the crates' code.

use crate::errors::{bad, runtime};
use moment_servo_core::camera::NormalizedPoint;
use moment_servo_core::robot::se3;
use nalgebra::{Isometry3, Matrix4};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// Largest deviation of a pose's rotation block from orthonormality accepted.
pub const ROTATION_TOL: f64 = 1e-9;

/// `obj` as a float64 array (numpy's own conversion: `numpy.asarray(obj,
/// dtype="float64")`), its shape and its values in row-major order.
pub fn f64_array(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj, "float64")).map_err(|e| bad(format!("{what} must be an array of numbers: {e}")))?;
    let a: PyReadonlyArrayDyn<'_, f64> = a.extract()?;
    let shape = a.shape().to_vec();
    let data: Vec<f64> = a.as_array().iter().copied().collect();
    Ok((shape, data))
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!("({})", s.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// An (N, 2) array of points.
pub fn points(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f64; 2]>> {
    let (shape, data) = f64_array(obj, what)?;
    match shape.as_slice() {
        [_, 2] => Ok(data.chunks_exact(2).map(|p| [p[0], p[1]]).collect()),
        [0] => Ok(Vec::new()),
        s => Err(bad(format!("{what} must be an (N, 2) array, got shape {}", shape_text(s)))),
    }
}

/// Polygon vertices (N, 2) in normalized image coordinates.
pub fn vertices(obj: &Bound<'_, PyAny>) -> PyResult<Vec<NormalizedPoint>> {
    Ok(points(obj, "vertices")?.into_iter().map(|[x, y]| NormalizedPoint::new(x, y)).collect())
}

/// A 4 x 4 homogeneous pose ([`se3::from_homogeneous`]).
pub fn pose(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Isometry3<f64>> {
    let (shape, data) = f64_array(obj, what)?;
    if shape != [4, 4] {
        return Err(bad(format!("{what} must be a 4 x 4 homogeneous matrix, got shape {}", shape_text(&shape))));
    }
    se3::from_homogeneous(&Matrix4::from_row_slice(&data), ROTATION_TOL).map_err(|e| bad(format!("{what}: {e}")))
}

/// A pose as its 4 x 4 homogeneous matrix.
pub fn pose_out<'py>(py: Python<'py>, p: &Isometry3<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let m = p.to_homogeneous();
    matrix(py, 4, 4, (0..16).map(|k| m[(k / 4, k % 4)]).collect())
}

/// A 2-D 8-bit image (H, W), row-major: `uint8` as it is, `bool` as 0 / 255.
pub fn image(obj: &Bound<'_, PyAny>) -> PyResult<(usize, usize, Vec<u8>)> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj,))?;
    let dtype: String = a.getattr("dtype")?.getattr("name")?.extract()?;
    let ndim: usize = a.getattr("ndim")?.extract()?;
    let shape: Vec<usize> = a.getattr("shape")?.extract()?;
    if ndim != 2 {
        return Err(bad(format!("image must be a 2-D (height, width) array, got shape {}", shape_text(&shape))));
    }
    let pixels: Vec<u8> = match dtype.as_str() {
        "uint8" => {
            let a: PyReadonlyArray2<'_, u8> = a.extract()?;
            a.as_array().iter().copied().collect()
        }
        "bool" => {
            let a: PyReadonlyArray2<'_, bool> = a.extract()?;
            a.as_array().iter().map(|&b| if b { u8::MAX } else { 0 }).collect()
        }
        d => return Err(bad(format!("image must be an 8-bit array (dtype uint8, or bool), got dtype {d}"))),
    };
    if shape[0] == 0 || shape[1] == 0 {
        return Err(bad(format!("image is empty (shape {})", shape_text(&shape))));
    }
    Ok((shape[1], shape[0], pixels))
}

/// A row-major (rows, cols) float64 array.
pub fn matrix<'py>(py: Python<'py>, rows: usize, cols: usize, data: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    Ok(Array2::from_shape_vec((rows, cols), data).map_err(|e| runtime(e.to_string()))?.into_pyarray(py))
}

/// A 1-D float64 array.
pub fn vector<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(data).into_pyarray(py)
}

/// A (H, W) uint8 array of an image's pixels.
pub fn gray<'py>(py: Python<'py>, width: usize, height: usize, pixels: Vec<u8>) -> PyResult<Bound<'py, PyArray2<u8>>> {
    Ok(Array2::from_shape_vec((height, width), pixels).map_err(|e| runtime(e.to_string()))?.into_pyarray(py))
}

/// A JSON text as Python objects (`json.loads`: floats to the bit, NaN
/// written as `null` read as `None`).
pub fn json<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// `(A, B, C)` of the plane 1/Z = A x + B y + C, finite.
pub fn plane(abc: [f64; 3]) -> PyResult<moment_servo_core::plane::Plane> {
    if let Some(v) = abc.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!("plane (A, B, C) must be finite, got {v}")));
    }
    Ok(moment_servo_core::plane::Plane::new(abc[0], abc[1], abc[2]))
}
