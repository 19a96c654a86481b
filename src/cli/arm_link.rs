//! The keyed arm link as the subcommands open it (feature `hardware`):
//! `udp://HOST:PORT`, the key file or none (loopback only), the arm
//! enabled, and homed by request where its encoders need it.

use anyhow::{Context, Result, bail};
use moment_servo_arm::udp_arm::{UdpArm, UdpArmConfig};
use moment_servo_link::key::ArmKey;
use std::net::{SocketAddr, ToSocketAddrs};
use std::path::Path;
use std::time::{Duration, Instant};

/// The address of `udp://HOST:PORT`.
pub fn parse_uri(uri: &str, flag: &str) -> Result<SocketAddr> {
    uri.strip_prefix("udp://")
        .and_then(|a| a.to_socket_addrs().ok()?.next())
        .with_context(|| format!("{flag} `{uri}`: expected udp://HOST:PORT"))
}

/// The link's key: the file's, or none.
pub fn key(path: Option<&Path>) -> Result<ArmKey> {
    Ok(match path {
        Some(p) => ArmKey::load(p)?,
        None => ArmKey::UNKEYED,
    })
}

/// The link to the arm at `uri` (`--arm udp://HOST:PORT`) for `dof` joints,
/// under the key file (none: loopback only, unless `insecure`) and the
/// link timeout, ms.
pub fn config(uri: &str, key_file: Option<&Path>, insecure: bool, link_timeout_ms: u64, dof: usize) -> Result<UdpArmConfig> {
    Ok(UdpArmConfig {
        key: key(key_file)?,
        link_timeout: Duration::from_millis(link_timeout_ms),
        insecure,
        ..UdpArmConfig::new(parse_uri(uri, "--arm")?, dof)
    })
}

/// Connects to the arm server at `addr` (`dof` joints) under `cfg`'s key
/// and timeouts, without enabling it (to read its joints).
pub fn connect(cfg: UdpArmConfig) -> Result<UdpArm> {
    let addr = cfg.server;
    UdpArm::connect(cfg).with_context(|| format!("connecting to the arm at {addr}"))
}

/// Connects as [`connect`], enables the arm and homes it by request where it
/// is not homed (at most 120 s); returns the link and its first state's
/// status line.
pub fn connect_enabled(cfg: UdpArmConfig) -> Result<(UdpArm, moment_servo_arm::ArmState)> {
    let mut udp = connect(cfg)?;
    udp.enable().context("enabling the arm")?;
    let mut first = udp.wait_state(0, Duration::from_secs(2)).context("waiting for the arm's state")?;
    if !first.status.homed {
        udp.home().context("homing the arm")?;
        let deadline = Instant::now() + Duration::from_secs(120);
        while !first.status.homed {
            if Instant::now() > deadline {
                bail!("the arm did not report homed within 120 s");
            }
            first = udp.wait_state(first.sequence, Duration::from_secs(2)).context("waiting for the arm to home")?;
        }
    }
    Ok((udp, first))
}
