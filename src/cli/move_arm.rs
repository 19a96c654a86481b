//! `moment-servo move`: a supervised joint-space move over the keyed link,
//! to the taught view or to given joints, at a capped fraction of the
//! arm's speed limits, stopped on any fault (`moment_servo_arm::joint_move`).
//! Where the arm ended is printed whether it arrived or stopped.

use std::path::PathBuf;

#[derive(clap::Args)]
#[cfg_attr(not(feature = "hardware"), allow(dead_code))]
#[command(group(clap::ArgGroup::new("goal").required(true).args(["to", "joints_deg"])))]
pub struct Args {
    /// The arm server, udp://HOST:PORT.
    #[arg(long, value_name = "udp://HOST:PORT")]
    arm: String,
    /// The arm's key file (64 hex digits, mode 0600). Without it, only an arm on loopback.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// Without a key, talk to an arm beyond loopback all the same.
    #[arg(long)]
    insecure: bool,
    /// The arm: a shipped robot (puma260, ur5e, fr3), a robot file or a URDF (its joints, their ranges and speed limits).
    #[arg(long, value_name = "NAME|FILE")]
    robot: PathBuf,
    /// The goal: taught:DIR, the joints a taught folder's joints.json holds.
    #[arg(long, value_name = "taught:DIR")]
    to: Option<String>,
    /// The goal: one angle per joint, degrees.
    #[arg(long, value_name = "DEG,DEG,...", value_delimiter = ',', allow_hyphen_values = true)]
    joints_deg: Option<Vec<f64>>,
    /// The speed cap: this fraction of each joint's speed limit (and of 4 rad/s^2), 0 < F <= 1.
    #[arg(long, value_name = "F", default_value_t = 0.1)]
    speed_fraction: f64,
    /// The move has arrived when every joint is this close to the goal, degrees.
    #[arg(long, value_name = "DEG", default_value_t = 0.05)]
    tolerance_deg: f64,
    /// The arm's state may be this old before the move stops (the link lost), ms.
    #[arg(long, default_value_t = 100)]
    link_timeout_ms: u64,
}

#[cfg(not(feature = "hardware"))]
pub fn run(_: Args) -> anyhow::Result<()> {
    anyhow::bail!("this build has no arm link: build with `cargo build --release --features hardware`")
}

#[cfg(feature = "hardware")]
pub use imp::run;
#[cfg(feature = "hardware")]
pub(crate) use imp::{goal_within_limits, interrupt_flag, move_limits, outcome_line, supervised_move};

#[cfg(feature = "hardware")]
mod imp {
    use super::Args;
    use anyhow::{Context, Result, bail};
    use moment_servo_arm::joint_move::{MoveLimits, MoveOutcome, move_to};
    use moment_servo_arm::udp_arm::UdpArm;
    use moment_servo_core::robot::Robot;
    use std::path::Path;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    pub fn run(args: Args) -> Result<()> {
        if !(args.tolerance_deg > 0.0 && args.tolerance_deg.is_finite()) {
            bail!("--tolerance-deg must be a positive number of degrees, got {}", args.tolerance_deg);
        }
        let (name, robot, goal) = match (&args.to, &args.joints_deg) {
            (Some(to), _) => {
                let dir = to.strip_prefix("taught:").with_context(|| format!("--to `{to}`: expected taught:DIR"))?;
                let taught = super::super::taught::Taught::load(Path::new(dir), &args.robot, false)?;
                let q = taught.q_taught.clone().with_context(|| {
                    format!("--to {to}: the folder holds no joints.json (taught without --arm): give the goal as --joints-deg")
                })?;
                (taught.robot_name, taught.robot, q)
            }
            (None, Some(deg)) => {
                let (name, robot) =
                    super::super::taught::open_robot(&args.robot).with_context(|| format!("--robot {}", args.robot.display()))?;
                if deg.len() != robot.dof() {
                    bail!("--joints-deg has {} angles, and the arm {name} has {} joints", deg.len(), robot.dof());
                }
                (name, robot, deg.iter().map(|d| d.to_radians()).collect())
            }
            (None, None) => bail!("give the goal: --to taught:DIR or --joints-deg"),
        };
        goal_within_limits(&robot, &goal, &name)?;
        let mut limits = move_limits(&robot, args.speed_fraction)?;
        let cfg = super::super::arm_link::config(&args.arm, args.key.as_deref(), args.insecure, args.link_timeout_ms, robot.dof())?;
        let addr = cfg.server;
        let (mut arm, first) = super::super::arm_link::connect_enabled(cfg)?;
        eprintln!("arm at {addr}: {name}, status {}", first.status);
        limits.tolerance_rad = args.tolerance_deg.to_radians();
        let stop = interrupt_flag()?;
        let out = supervised_move(&mut arm, &goal, &limits, &stop)?;
        let line = outcome_line(&out, &goal, args.speed_fraction);
        drop(arm);
        match out.stopped {
            None => {
                println!("{line}");
                Ok(())
            }
            Some(e) => {
                eprintln!("{line}");
                Err(anyhow::Error::new(e).context("move stopped"))
            }
        }
    }

    /// A move's caps at `fraction` (0 < f <= 1, `--speed-fraction`) of the
    /// URDF's speed limits ([`MoveLimits::fraction_of`]).
    pub fn move_limits(robot: &Robot, fraction: f64) -> Result<MoveLimits> {
        if !(fraction > 0.0 && fraction <= 1.0) {
            bail!("--speed-fraction must lie in (0, 1], got {fraction}");
        }
        Ok(MoveLimits::fraction_of(&robot.limits().iter().map(|l| l.velocity).collect::<Vec<_>>(), fraction))
    }

    /// Refuses a goal outside the arm's joint ranges, naming the joint.
    pub fn goal_within_limits(robot: &Robot, goal: &[f64], name: &str) -> Result<()> {
        for (j, (q, l)) in goal.iter().zip(robot.limits()).enumerate() {
            if !q.is_finite() || !l.contains(*q) {
                bail!(
                    "the goal's joint {} at {:.2} deg lies outside the arm {name}'s range [{:.1}, {:.1}] deg",
                    j + 1,
                    q.to_degrees(),
                    l.lower.to_degrees(),
                    l.upper.to_degrees()
                );
            }
        }
        Ok(())
    }

    /// Ctrl-C sets the flag (installed once per process).
    pub fn interrupt_flag() -> Result<Arc<AtomicBool>> {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).map_err(|e| anyhow::anyhow!("installing the Ctrl-C handler: {e}"))?;
        Ok(stop)
    }

    /// One supervised move of `arm` to `goal` (the arm stopped at its end).
    pub fn supervised_move(arm: &mut UdpArm, goal: &[f64], limits: &MoveLimits, stop: &AtomicBool) -> Result<MoveOutcome> {
        Ok(move_to(arm, goal, limits, &|| stop.load(Ordering::SeqCst))?)
    }

    /// Where the move ended, one line.
    pub fn outcome_line(out: &MoveOutcome, goal: &[f64], fraction: f64) -> String {
        let deg = |q: &[f64]| q.iter().map(|x| format!("{:.3}", x.to_degrees())).collect::<Vec<_>>().join(", ");
        let at = out.last.as_ref().map_or("unknown (no state)".to_string(), |s| format!("[{}] deg", deg(&s.q_rad)));
        let head = match &out.stopped {
            None => "moved".to_string(),
            Some(e) => format!("stopped: {e}"),
        };
        format!(
            "{head}; the arm stands at {at}, {:.3} deg from the goal [{}] deg at most, after {:.2} s (planned {:.2} s at {:.0} % of the speed limits)",
            out.largest_error_rad.to_degrees(),
            deg(goal),
            out.elapsed_s,
            out.planned_s,
            fraction * 100.0
        )
    }
}
