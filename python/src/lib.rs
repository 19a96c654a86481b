//! `moment_servo._native`: the Python extension module of moment-servo.
//!
//! A thin layer over the core, vision, workbench and sim crates: numpy
//! arrays in, the crates' own functions, numpy arrays and dicts out. No
//! formula lives here; each function's docstring names the crate function it
//! calls and the definition behind it. Errors become Python exceptions with
//! the messages the command line prints (`FileNotFoundError` for a missing
//! file, `ValueError` for bad input, `RuntimeError` for a renderer or
//! simulator failure), inputs are checked before they reach code that would
//! panic, and the long calls (renders, grids, training, runs, sweeps) release
//! the GIL.

mod arrays;
mod errors;
mod estimator;
mod moments;
mod sim;
mod source;

use pyo3::prelude::*;

/// moment-servo: image-moment visual servoing of planar objects.
#[pymodule(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    moments::register(m)?;
    estimator::register(m)?;
    sim::register(m)?;
    Ok(())
}
