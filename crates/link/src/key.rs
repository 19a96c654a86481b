//! The pre-shared key of an arm link, its file, and the link's randomness.
//!
//! One 256-bit key is shared by the arm and the controllers allowed to command
//! it. It never travels: every datagram carries a MAC under a key derived from
//! it (see [`crate::protocol`]). The key file holds the key as 64 hexadecimal
//! digits (whitespace and a trailing newline allowed) and must be readable by
//! its owner only (mode 0600 or stricter): a key others can read is no key.
//!
//! An arm without a key uses [`ArmKey::UNKEYED`], all zero bytes: its MACs then
//! catch corruption as a checksum does, and authenticate nothing.

use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Bytes in a nonce of the handshake.
pub const NONCE_LEN: usize = 16;

/// A 256-bit pre-shared key. Its `Debug` form does not print it.
#[derive(Clone, PartialEq, Eq)]
pub struct ArmKey([u8; ArmKey::LEN]);

/// Why a key could not be made, read or written.
#[derive(Debug, Error)]
pub enum KeyError {
    #[error("cannot read the key file {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write the key file {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error(
        "the key file {} is readable by others (mode {mode:03o}); make it the owner's only: chmod 600 {}",
        path.display(),
        path.display()
    )]
    Permissions { path: PathBuf, mode: u32 },
    #[error("the key file {} does not hold a key: {reason} (expected 64 hexadecimal digits)", path.display())]
    Format { path: PathBuf, reason: HexKeyError },
    #[error("the system's random source failed: {0}")]
    Random(getrandom::Error),
}

/// Why a text is not a key's 64 hexadecimal digits ([`ArmKey::from_hex`]).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum HexKeyError {
    /// The text holds this many digits (whitespace aside), not 64.
    #[error("{0} hexadecimal digits")]
    Length(usize),
    /// A character that is not a hexadecimal digit.
    #[error("`{0}` is not a hexadecimal digit")]
    NotHex(char),
    /// All 64 digits are zero: the key everyone knows, [`ArmKey::UNKEYED`].
    #[error("the all-zero key is the public key of an unkeyed arm")]
    Unkeyed,
}

impl ArmKey {
    /// Bytes in a key.
    pub const LEN: usize = 32;

    /// The key of an arm that has none: all zero bytes, known to everyone.
    pub const UNKEYED: ArmKey = ArmKey([0; ArmKey::LEN]);

    pub const fn from_bytes(bytes: [u8; ArmKey::LEN]) -> Self {
        ArmKey(bytes)
    }

    /// A fresh key from the operating system's random source.
    pub fn generate() -> Result<Self, KeyError> {
        let mut k = [0u8; ArmKey::LEN];
        getrandom::fill(&mut k).map_err(KeyError::Random)?;
        Ok(ArmKey(k))
    }

    /// Whether this is [`ArmKey::UNKEYED`].
    pub fn is_unkeyed(&self) -> bool {
        self.0 == [0; ArmKey::LEN]
    }

    pub(crate) fn bytes(&self) -> &[u8; ArmKey::LEN] {
        &self.0
    }

    /// The key from 64 hexadecimal digits; whitespace between them is ignored.
    pub fn from_hex(text: &str) -> Result<Self, HexKeyError> {
        let digits: Vec<u8> = text.bytes().filter(|b| !b.is_ascii_whitespace()).collect();
        if digits.len() != 2 * ArmKey::LEN {
            return Err(HexKeyError::Length(digits.len()));
        }
        let nibble = |c: u8| (c as char).to_digit(16).map(|d| d as u8).ok_or(HexKeyError::NotHex(c as char));
        let mut k = [0u8; ArmKey::LEN];
        for (i, pair) in digits.chunks_exact(2).enumerate() {
            k[i] = nibble(pair[0])? << 4 | nibble(pair[1])?;
        }
        let key = ArmKey(k);
        if key.is_unkeyed() {
            return Err(HexKeyError::Unkeyed);
        }
        Ok(key)
    }

    /// The key as 64 lowercase hexadecimal digits.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Reads a key file, refusing one that its group or others may read.
    pub fn load(path: &Path) -> Result<Self, KeyError> {
        let file = std::fs::File::open(path).map_err(|source| KeyError::Read { path: path.into(), source })?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = file.metadata().map_err(|source| KeyError::Read { path: path.into(), source })?.permissions().mode();
            if mode & 0o077 != 0 {
                return Err(KeyError::Permissions { path: path.into(), mode: mode & 0o777 });
            }
        }
        let mut text = String::new();
        std::io::Read::read_to_string(&mut { file }, &mut text).map_err(|source| KeyError::Read { path: path.into(), source })?;
        ArmKey::from_hex(&text).map_err(|reason| KeyError::Format { path: path.into(), reason })
    }

    /// Writes the key to a new file that only its owner may read (0600);
    /// refuses to replace an existing file.
    pub fn write_new(&self, path: &Path) -> Result<(), KeyError> {
        use std::io::Write;
        let mut opts = std::fs::OpenOptions::new();
        opts.write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut opts, 0o600);
        let mut f = opts.open(path).map_err(|source| KeyError::Write { path: path.into(), source })?;
        writeln!(f, "{}", self.to_hex()).and_then(|()| f.sync_all()).map_err(|source| KeyError::Write { path: path.into(), source })
    }
}

impl fmt::Debug for ArmKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.is_unkeyed() { "ArmKey(unkeyed)" } else { "ArmKey(..)" })
    }
}

/// A fresh nonce from the operating system's random source.
pub fn nonce() -> Result<[u8; NONCE_LEN], KeyError> {
    let mut n = [0u8; NONCE_LEN];
    getrandom::fill(&mut n).map_err(KeyError::Random)?;
    Ok(n)
}

/// A fresh non-zero session id from the operating system's random source.
pub fn session_id() -> Result<u64, KeyError> {
    loop {
        let id = getrandom::u64().map_err(KeyError::Random)?;
        if id != 0 {
            return Ok(id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("moment-servo-key-{}-{name}", std::process::id()))
    }

    #[test]
    fn a_key_round_trips_through_its_file_and_hides_in_debug() {
        let k = ArmKey::generate().unwrap();
        assert!(!k.is_unkeyed());
        let p = tmp("roundtrip");
        let _ = std::fs::remove_file(&p);
        k.write_new(&p).unwrap();
        assert_eq!(ArmKey::load(&p).unwrap(), k);
        assert!(matches!(k.write_new(&p), Err(KeyError::Write { .. })), "replaced an existing key file");
        assert!(!format!("{k:?}").contains(&k.to_hex()[..8]));
        std::fs::remove_file(&p).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_others_can_read_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let p = tmp("perm");
        let _ = std::fs::remove_file(&p);
        ArmKey::generate().unwrap().write_new(&p).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = ArmKey::load(&p).unwrap_err();
        assert!(matches!(e, KeyError::Permissions { mode: 0o644, .. }), "{e}");
        assert!(e.to_string().contains("chmod 600"), "{e}");
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn malformed_keys_are_refused_with_their_reason() {
        assert_eq!(ArmKey::from_hex("abcd").unwrap_err(), HexKeyError::Length(4));
        assert!(ArmKey::from_hex("abcd").unwrap_err().to_string().contains("4 hexadecimal digits"));
        assert_eq!(ArmKey::from_hex(&"g".repeat(64)).unwrap_err(), HexKeyError::NotHex('g'));
        assert!(ArmKey::from_hex(&"g".repeat(64)).unwrap_err().to_string().contains("`g`"));
        assert_eq!(ArmKey::from_hex(&"0".repeat(64)).unwrap_err(), HexKeyError::Unkeyed);
        assert!(ArmKey::from_hex(&"0".repeat(64)).unwrap_err().to_string().contains("unkeyed"));
        let k = ArmKey::from_hex(&format!("{}\n{}\n", "0123456789abcdef".repeat(2), "FEDCBA9876543210".repeat(2))).unwrap();
        assert_eq!(k.bytes()[0], 0x01);
        assert_eq!(k.bytes()[31], 0x10);
        assert!(matches!(ArmKey::load(Path::new("/nonexistent/key")), Err(KeyError::Read { .. })));
    }

    #[test]
    fn nonces_and_session_ids_are_fresh() {
        assert_ne!(nonce().unwrap(), nonce().unwrap());
        assert_ne!(session_id().unwrap(), 0);
    }
}
