//! How the package images a target: the renderer names (one table with the
//! command line's `--renderer`) and the moment sources they make.

use crate::errors::{bad, runtime, value};
use moment_servo_core::Named;
use moment_servo_core::camera::Intrinsics;
use moment_servo_core::source::MomentSource;
use moment_servo_sim::assemble;
use moment_servo_sim::render::{RenderError, RendererKind};
use moment_servo_workbench::resolve::Imaging;
use pyo3::prelude::*;

/// A renderer error: `RuntimeError` when no renderer could be made or it
/// failed (no adapter, a wgpu error, a poisoned lock), else the input's `ValueError`.
pub fn render_err(e: RenderError) -> PyErr {
    match e {
        RenderError::NoAdapter(_) | RenderError::Gpu(_) | RenderError::Poisoned(_) => runtime(e.to_string()),
        e => value(e),
    }
}

pub fn renderer_kind(name: &str) -> PyResult<RendererKind> {
    RendererKind::from_name(name).ok_or_else(|| {
        bad(format!(
            "renderer must be one of {}, got \"{name}\"",
            RendererKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
        ))
    })
}

/// The moment source of a renderer name: `exact` (the analytic camera) or a
/// rasterizer (`cpu`, `wgpu`, `auto`), with its description.
pub fn moment_source(renderer: &str, cam: Intrinsics, supersample: u32) -> PyResult<Box<dyn MomentSource>> {
    Ok(source_described(imaging(renderer)?, cam, supersample)?.0)
}

pub fn source_described(imaging: Imaging, cam: Intrinsics, supersample: u32) -> PyResult<(Box<dyn MomentSource>, String)> {
    cam.validate().map_err(value)?;
    assemble::ideal_source(imaging, cam, supersample).map_err(render_err)
}

/// The imaging of a renderer name, as the command line's `--renderer`.
pub fn imaging(name: &str) -> PyResult<Imaging> {
    Imaging::from_name(name).ok_or_else(|| {
        bad(format!("renderer must be one of {}, got \"{name}\"", Imaging::ALL.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")))
    })
}
