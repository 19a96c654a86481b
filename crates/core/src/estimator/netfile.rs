//! The network file: a versioned JSON document holding the architecture,
//! normalization and weights ([`Mlp`]), the inputs it reads, the outputs it
//! gives, how it was trained and what from (target, camera, grid range/step,
//! the grid file's SHA-256).
//!
//! ```json
//! { "format": "moment-servo tilt net", "version": 1,
//!   "inputs": ["c1", "c2", "c3", "c4"], "outputs": ["beta_deg", "gamma_deg"],
//!   "network": { "n_in": 4, "n_hidden": 40, "n_out": 2, "w1": [...], ... },
//!   "provenance": { "target": "whale", "camera": {...}, "range_deg": 40, ... },
//!   "training": { "config": {...}, "report": {...} },
//!   "reference": { "half_range_deg": 54, "step_deg": 1, "n": 109, "width": 7, "values": [...] } }
//! ```

use super::features::Feature;
use super::mlp::Mlp;
use super::reference::ReferenceTable;
use super::spec::{GridSpec, TrainConfig, TrainReport};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// The `format` field of every network file.
pub const NET_FORMAT: &str = "moment-servo tilt net";
/// The version this build reads and writes.
pub const NET_VERSION: u32 = 1;
/// The outputs a tilt network gives, in order.
pub const NET_OUTPUTS: [&str; 2] = ["beta_deg", "gamma_deg"];

/// Errors of reading a network file; each names the file.
#[derive(Debug, Error)]
pub enum NetError {
    #[error("cannot read network {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("network {path} is not valid JSON (truncated?): {message}")]
    Json { path: String, message: String },
    #[error("{path} is not a moment-servo tilt network (`format` is {found}, expected \"{NET_FORMAT}\")")]
    Format { path: String, found: String },
    #[error("network {path} has version {found}; this build reads version {NET_VERSION}")]
    Version { path: String, found: String },
    #[error("network {path}: {message}")]
    Invalid { path: String, message: String },
    /// The weights do not fit the architecture, or are not finite.
    #[error("network {path}: {source}")]
    Network { path: String, source: super::mlp::MlpError },
    #[error("network {path} reads inputs [{got}], expected [{expected}]")]
    Inputs { path: String, got: String, expected: String },
}

/// Where a network's training data came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    #[serde(flatten)]
    pub grid: GridSpec,
    /// SHA-256 of the grid file's bytes.
    pub grid_sha256: String,
    /// The grid file's name as given to `train`.
    pub grid_file: String,
    /// Area of the fronto-parallel view at Z_d, pixels (a_d,00 of eq. 23).
    pub desired_area_px: f64,
    /// moment-servo version that trained it.
    pub trained_by: String,
}

/// Training settings and outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Training {
    pub config: TrainConfig,
    pub report: TrainReport,
}

/// A network file in memory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetFile {
    pub format: String,
    pub version: u32,
    pub inputs: Vec<Feature>,
    pub outputs: Vec<String>,
    pub network: Mlp,
    pub provenance: Provenance,
    pub training: Training,
    /// The estimator's reference quantities over the reading
    /// ([`ReferenceTable`]), written by `train`. Optional: without it the
    /// estimator computes them exactly, 14-58 times slower (results/benchmarks.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<ReferenceTable>,
    /// The grid target's outline in the object plane, metres, as `[x, y]`
    /// pairs: the file then needs no target file (`learn` writes it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outline: Option<Vec<[f64; 2]>>,
}

impl NetFile {
    pub fn new(inputs: Vec<Feature>, network: Mlp, provenance: Provenance, training: Training) -> Self {
        Self {
            format: NET_FORMAT.into(),
            version: NET_VERSION,
            inputs,
            outputs: NET_OUTPUTS.iter().map(|s| s.to_string()).collect(),
            network,
            provenance,
            training,
            reference: None,
            outline: None,
        }
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a net file serializes")
    }

    /// Parses and checks a network file's text; `path` names it in errors.
    /// Checks, in order: JSON, `format`, `version`, the fields, the
    /// architecture against the arrays, the inputs and outputs.
    pub fn from_json(text: &str, path: &str) -> Result<Self, NetError> {
        let p = || path.to_string();
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| NetError::Json { path: p(), message: e.to_string() })?;
        let format = v.get("format");
        if format.and_then(|f| f.as_str()) != Some(NET_FORMAT) {
            return Err(NetError::Format { path: p(), found: format.map_or("missing".into(), |f| f.to_string()) });
        }
        let version = v.get("version");
        if version.and_then(|x| x.as_u64()) != Some(NET_VERSION as u64) {
            return Err(NetError::Version { path: p(), found: version.map_or("missing".into(), |x| x.to_string()) });
        }
        let net: NetFile = serde_json::from_value(v).map_err(|e| NetError::Invalid { path: p(), message: e.to_string() })?;
        net.network.check().map_err(|source| NetError::Network { path: p(), source })?;
        if net.inputs.len() != net.network.n_in {
            return Err(NetError::Invalid {
                path: p(),
                message: format!("{} inputs listed for a network with {} inputs", net.inputs.len(), net.network.n_in),
            });
        }
        if let Some(table) = &net.reference {
            table.check(net.inputs.len()).map_err(|e| NetError::Invalid { path: p(), message: e.to_string() })?;
        }
        if net.outputs != NET_OUTPUTS || net.network.n_out != 2 {
            return Err(NetError::Invalid { path: p(), message: format!("outputs must be {NET_OUTPUTS:?}, got {:?}", net.outputs) });
        }
        Ok(net)
    }

    /// Reads a network file.
    pub fn read(path: &Path) -> Result<Self, NetError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| NetError::Io { path: shown.clone(), source })?;
        Self::from_json(&text, &shown)
    }

    /// Errors unless the network reads exactly `expected`.
    pub fn expect_inputs(&self, expected: &[Feature], path: &str) -> Result<(), NetError> {
        if self.inputs != expected {
            let join = |v: &[Feature]| v.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(", ");
            return Err(NetError::Inputs { path: path.into(), got: join(&self.inputs), expected: join(expected) });
        }
        Ok(())
    }
}
