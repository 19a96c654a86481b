//! `moment-servo keygen FILE`: a fresh 256-bit key for the arm link, from the
//! operating system's random source, written as 64 hex digits to a new file of
//! mode 0600. Give the same file to the arm (`serve-sim --key`, or the real
//! arm's server) and to its controllers (`run --backend hardware --key`).

use anyhow::Result;
use moment_servo_link::key::ArmKey;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The key file to create (an existing file is never replaced).
    file: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    ArmKey::generate()?.write_new(&args.file)?;
    eprintln!("wrote a new arm key to {} (mode 0600)", args.file.display());
    Ok(())
}
