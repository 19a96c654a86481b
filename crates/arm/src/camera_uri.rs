//! Camera URIs, as `run --camera URI` will take them:
//!
//! - `aravis://` (the first camera aravis finds), `aravis://DEVICE` (an aravis
//!   id, a name such as `Aravis-Fake-GV01`, or an IP address), with an optional
//!   `?format=mono8|mono10|mono16` (default mono8);
//! - `v4l2:///dev/videoN`;
//! - `sim://HOST:PORT`, the simulator's camera of `serve-sim`.
//!
//! Parsing is pure and always built; opening needs the camera's feature.

use crate::{Camera, CameraError};

/// Grey formats a URI can ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UriFormat {
    Mono8,
    Mono10,
    Mono16,
}

/// A parsed camera URI.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CameraUri {
    Aravis {
        device: Option<String>,
        format: UriFormat,
    },
    V4l2 {
        path: String,
    },
    /// The simulator's camera (`serve-sim`) over TCP.
    Sim {
        addr: std::net::SocketAddr,
    },
}

fn bad(uri: &str, reason: impl Into<String>) -> CameraError {
    CameraError::CameraUri { uri: uri.to_string(), reason: reason.into() }
}

/// Parses a camera URI (see the module doc).
pub fn parse_camera_uri(uri: &str) -> Result<CameraUri, CameraError> {
    if let Some(rest) = uri.strip_prefix("aravis://") {
        let (device, query) = match rest.split_once('?') {
            Some((d, q)) => (d, Some(q)),
            None => (rest, None),
        };
        let mut format = UriFormat::Mono8;
        for kv in query.into_iter().flat_map(|q| q.split('&')).filter(|s| !s.is_empty()) {
            match kv.split_once('=') {
                Some(("format", "mono8")) => format = UriFormat::Mono8,
                Some(("format", "mono10")) => format = UriFormat::Mono10,
                Some(("format", "mono16")) => format = UriFormat::Mono16,
                Some(("format", other)) => return Err(bad(uri, format!("format `{other}`: expected mono8, mono10 or mono16"))),
                _ => return Err(bad(uri, format!("unknown parameter `{kv}` (only `format`)"))),
            }
        }
        let device = (!device.is_empty()).then(|| device.to_string());
        return Ok(CameraUri::Aravis { device, format });
    }
    if let Some(path) = uri.strip_prefix("v4l2://") {
        if !path.starts_with('/') {
            return Err(bad(uri, "expected an absolute device path, as in v4l2:///dev/video0"));
        }
        return Ok(CameraUri::V4l2 { path: path.to_string() });
    }
    if let Some(addr) = uri.strip_prefix("sim://") {
        let addr = addr.parse().map_err(|e| bad(uri, format!("expected sim://HOST:PORT with a numeric host: {e}")))?;
        return Ok(CameraUri::Sim { addr });
    }
    Err(bad(uri, "expected aravis://[DEVICE][?format=mono8|mono10|mono16], v4l2:///dev/videoN or sim://HOST:PORT"))
}

/// Opens the camera a URI names.
pub fn open_camera(uri: &str) -> Result<Box<dyn Camera>, CameraError> {
    match parse_camera_uri(uri)? {
        #[cfg(feature = "camera-aravis")]
        CameraUri::Aravis { device, format } => {
            use crate::aravis_camera::{AravisCamera, AravisConfig, MonoFormat};
            let mut cfg = AravisConfig::new(device);
            cfg.format = match format {
                UriFormat::Mono8 => MonoFormat::Mono8,
                UriFormat::Mono10 => MonoFormat::Mono10,
                UriFormat::Mono16 => MonoFormat::Mono16,
            };
            Ok(Box::new(AravisCamera::open(&cfg)?))
        }
        #[cfg(not(feature = "camera-aravis"))]
        CameraUri::Aravis { .. } => Err(bad(uri, "this build has no aravis support (cargo feature `camera-aravis`)")),
        #[cfg(feature = "camera-v4l2")]
        CameraUri::V4l2 { path } => Ok(Box::new(crate::v4l2_camera::V4l2Camera::open(&path)?)),
        #[cfg(not(feature = "camera-v4l2"))]
        CameraUri::V4l2 { .. } => Err(bad(uri, "this build has no V4L2 support (cargo feature `camera-v4l2`)")),
        CameraUri::Sim { addr } => Ok(Box::new(crate::sim_camera::SimCamera::connect(addr, std::time::Duration::from_secs(2))?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uris_parse_or_say_why_not() {
        assert_eq!(parse_camera_uri("aravis://").unwrap(), CameraUri::Aravis { device: None, format: UriFormat::Mono8 });
        assert_eq!(
            parse_camera_uri("aravis://127.0.0.1?format=mono16").unwrap(),
            CameraUri::Aravis { device: Some("127.0.0.1".into()), format: UriFormat::Mono16 }
        );
        assert_eq!(parse_camera_uri("v4l2:///dev/video0").unwrap(), CameraUri::V4l2 { path: "/dev/video0".into() });
        assert_eq!(parse_camera_uri("sim://127.0.0.1:7001").unwrap(), CameraUri::Sim { addr: "127.0.0.1:7001".parse().unwrap() });
        for bad in ["aravis://x?format=rgb8", "aravis://x?gain=3", "v4l2://video0", "http://cam", "sim://localhost", ""] {
            let e = parse_camera_uri(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
