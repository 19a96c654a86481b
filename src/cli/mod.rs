//! Subcommands of `moment-servo`. Each is thin: parse arguments, call the
//! library, write files. Bad input is one line on stderr and exit status 2.

mod args;
#[cfg(feature = "hardware")]
mod arm_link;
#[cfg(feature = "sim")]
mod compare;
mod eval;
mod grid;
#[cfg(feature = "hardware")]
mod grid_arm;
mod inspect;
mod keygen;
mod learn;
mod move_arm;
#[cfg(feature = "sim")]
mod render;
mod ros2;
mod run;
mod serve_arm;
#[cfg(feature = "sim")]
mod serve_sim;
#[cfg(feature = "sim")]
mod serve_ur;
mod source;
mod sweep;
#[cfg(feature = "hardware")]
mod taught;
mod teach;
mod train;
mod usage;

pub use usage::usage_markdown;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use moment_servo_core::Named;
use std::process::ExitCode;

/// The parser of a [`Named`] set (the methods, the renderers): its names,
/// each with its help line in `--help`.
pub(crate) fn choice<T: Named + Send + Sync>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(T::ALL.iter().map(|v| PossibleValue::new(v.name()).help(v.help())))
        .map(|name| T::from_name(&name).expect("clap admits only the listed names"))
}

/// An error and its causes on one line, joined by ": ", each cause once: a
/// cause whose text its parent already shows (the `{source}` of a typed
/// error's message) is not repeated.
pub(crate) fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

#[derive(Parser)]
#[command(name = "moment-servo", version, about = "Image-moment visual servoing of planar objects")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Moments, invariants, alpha and interaction matrices of a polygon or an image, to stdout.
    Inspect(inspect::Args),
    /// The camera image of a target seen from a given pose, to the PNG of --out.
    #[cfg(feature = "sim")]
    Render(render::Args),
    /// Render a target at every (beta, gamma) of a grid; the moments and invariants to the CSV of --out.
    Grid(grid::Args),
    /// Train a tilt network (MLP, Levenberg-Marquardt) on a grid CSV, to the JSON of --out.
    Train(train::Args),
    /// An outline or a mask to a tilt network: the recipe chosen from the outline, a verdict before training; the JSON of --out.
    Learn(learn::Args),
    /// (Re)compute the reference table of a network file (its weights untouched), to --out.
    Tabulate(train::TabulateArgs),
    /// Test a tilt network on the half-step grid (and off the training manifold); CSV and heat maps to --out (default out/eval).
    Eval(eval::Args),
    /// One servo run of a scene (the simulated arm, or --backend hardware); log, summary and plots to --out (default out/run).
    Run(run::Args),
    /// Tasks x methods in parallel; compare.md, compare.json and each run to --out (default out/compare).
    #[cfg(feature = "sim")]
    Compare(compare::Args),
    /// The simulated arm and camera of a scene behind the hardware interfaces (UDP arm server, TCP camera); prints their addresses.
    #[cfg(feature = "sim")]
    ServeSim(serve_sim::Args),
    /// The servo as a ROS 2 node (feature `ros2`): image, CameraInfo and /joint_states in, joint velocities or a camera twist out; log to --out (default out/ros2).
    Ros2(ros2::Args),
    /// The arm server over a real arm's joint driver (--driver ur://HOST: a UR e-Series over RTDE); prints its address.
    ServeArm(serve_arm::Args),
    /// A supervised joint-space move of the arm over the keyed link (feature `hardware`): to a taught view or to joints, at a capped speed, stopped on any fault.
    Move(move_arm::Args),
    /// Teach a cell its object from the camera at the desired view (feature `hardware`): outline, s*, network and manifest to --out.
    Teach(teach::Args),
    /// Servo runs from random initial poses (free camera): success rates, times, maps to --out (default out/sweep); shardable.
    Sweep(sweep::Args),
    /// Joins the outputs of `sweep --shard K/N` into the result of one sweep, in --out (default out/sweep).
    Merge(sweep::MergeArgs),
    /// A new 256-bit key for the arm link, to a file only its owner can read (for `--key`).
    Keygen(keygen::Args),
}

/// Runs the command line; user errors exit with status 2.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(args) => inspect::run(args),
        #[cfg(feature = "sim")]
        Command::Render(args) => render::run(args),
        Command::Grid(args) => grid::run(args),
        Command::Train(args) => train::run(args),
        Command::Learn(args) => learn::run(args),
        Command::Tabulate(args) => train::tabulate(args),
        Command::Eval(args) => eval::run(args),
        Command::Run(args) => run::run(args),
        #[cfg(feature = "sim")]
        Command::Compare(args) => compare::run(args),
        #[cfg(feature = "sim")]
        Command::ServeSim(args) => serve_sim::run(args),
        Command::ServeArm(args) => serve_arm::run(args),
        Command::Ros2(args) => ros2::run(args),
        Command::Move(args) => move_arm::run(args),
        Command::Teach(args) => teach::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Merge(args) => sweep::merge(args),
        Command::Keygen(args) => keygen::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_line(&e));
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// A typed error whose message shows its source, under a context: each
    /// text once, in order.
    #[test]
    fn an_error_line_states_each_cause_once() {
        let e = moment_servo_workbench::scene::Scene::load(std::path::Path::new("/nonexistent/x.toml")).unwrap_err();
        let e = anyhow::Error::new(e).context("running x");
        let line = super::error_line(&e);
        assert_eq!(line.matches("os error").count(), 1, "{line}");
        assert!(line.starts_with("running x: cannot read scene /nonexistent/x.toml: "), "{line}");
    }

    /// Every subcommand's help: a line saying what it does, a help line on
    /// every argument, and no rustdoc syntax (clap shows doc comments as written).
    #[test]
    fn help_is_plain_and_complete() {
        let mut cli = Cli::command();
        cli.build();
        for sub in cli.get_subcommands() {
            let name = sub.get_name();
            if name == "help" {
                continue;
            }
            assert!(sub.get_about().is_some(), "{name} has no about line");
            for arg in sub.get_arguments() {
                let id = arg.get_id().as_str();
                if id == "help" || id == "version" {
                    continue;
                }
                assert!(arg.get_help().is_some() || arg.get_long_help().is_some(), "{name} --{id} has no help");
            }
            let text = sub.clone().render_long_help().to_string();
            for bad in ["[`", "`]", "](", "[crate::", "::"] {
                assert!(!text.contains(bad), "{name} --help shows `{bad}`:\n{text}");
            }
        }
    }
}
