//! `moment-servo serve-sim --emulate ur`: the simulated arm of a scene behind
//! a UR e-Series controller's own interfaces ([`crate::cell::ur`]), and the
//! simulator's camera. Prints the addresses, then serves until killed or for
//! `--duration-s`.

use crate::cell::ur::{UrEmulatorConfig, serve_ur};
use anyhow::{Context, Result, bail};
use moment_servo_workbench::scene::Scene;
use std::io::Write;
use std::net::{IpAddr, SocketAddr};

/// The controllers `serve-sim` can emulate.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Emulate {
    /// A UR e-Series: RTDE, dashboard and script ports.
    Ur,
}

/// How long the emulated cell serves, where its arm starts, and where its
/// report goes (serve-sim's `--duration-s`, `--start`, `--report`).
pub struct Serving<'a> {
    pub duration_s: Option<f64>,
    pub start: crate::cell::Start,
    pub report: Option<&'a std::path::Path>,
}

pub fn run(
    controller: Emulate,
    scene: &Scene,
    bind: IpAddr,
    camera_port: u16,
    camera: &super::args::CameraArgs,
    serving: Serving<'_>,
) -> Result<()> {
    let Serving { duration_s, start, report } = serving;
    match controller {
        Emulate::Ur => {}
    }
    // A UR controller drives a UR arm: its URDF's robot is named ur*, with six joints.
    if !scene.robot.model.name.starts_with("ur") || scene.robot.dof() != 6 {
        bail!(
            "--emulate ur needs a UR arm (--robot ur5e); the scene's robot is the {} ({} joints)",
            scene.robot.model.name,
            scene.robot.dof()
        );
    }
    let cfg = UrEmulatorConfig { start, ..UrEmulatorConfig::new(bind) };
    let served = serve_ur(scene, &cfg, SocketAddr::new(bind, camera_port), camera.supersample, camera.ideal_camera)
        .with_context(|| format!("serving {} behind an emulated UR", scene.shown()))?;
    let mut out = std::io::stdout();
    writeln!(
        out,
        "ur ur://{bind} (RTDE {bind}:{}, dashboard {bind}:{}, script {bind}:{} and {bind}:{})",
        cfg.rtde_port, cfg.dashboard_port, cfg.secondary_port, cfg.realtime_port
    )?;
    writeln!(out, "camera sim://{}", served.camera.addr())?;
    let q = served.ur.q().unwrap_or_default();
    writeln!(out, "joints {}", q.iter().map(|v| format!("{v:.9}")).collect::<Vec<_>>().join(" "))?;
    out.flush()?;
    eprintln!("serving {} ({}) behind an emulated UR e-Series, powered off; Ctrl-C stops", scene.name, scene.robot.model.name);
    let served_s = crate::cell::serve_until(duration_s)?;
    if let Some((robot, safety, status)) = served.ur.modes() {
        eprintln!(
            "ur: robot mode {}, safety mode {}, program status {status}; {} late cycles",
            robot.name(),
            safety.name(),
            served.ur.overruns()
        );
    }
    if let Some(path) = report {
        crate::cell::write_report(path, scene, &served.world, start, served_s)?;
    }
    Ok(())
}
