//! The servoing methods, as data. A method is either one of the paper's
//! feature sets [x_g, y_g, a, m_x, m_y, alpha] with a choice of where the
//! tilt, the depth and the range of alpha come from ([`Method::Features`]),
//! or a form of the Tahri-Chaumette 2005 baseline ([`Method::Tahri`]). The
//! named presets the command line and the files use, with their help lines
//! and plot colours, are one table, [`PRESETS`].

use crate::control::Inverse;
use crate::control::tahri::{Interaction, InvariantChoice, PlaneChoice, Variant};
use serde::{Deserialize, Serialize};

/// Where the loop's tilt (beta, gamma) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TiltSource {
    /// The tilt estimator (the paper's network).
    Estimator,
    /// The simulation's true tilt (an oracle ablation).
    Truth,
}

/// Where the depth Z and the plane 1/Z = A x + B y + C of the interaction
/// matrix come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DepthSource {
    /// The paper's: Z = Z_d sqrt(a* / a) from the area, and the plane of the
    /// tilt through it.
    Area,
    /// As `Area`, with the depth corrected for the tilt
    /// ([`super::tilt_corrected_depth`]).
    AreaTiltCorrected,
    /// Z = Z_d and A = B = 0 throughout (the constant-depth baseline).
    Constant,
    /// The simulation's true plane (an oracle ablation).
    Truth,
}

/// The range of the orientation alpha.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AlphaRange {
    /// Modulo pi, as the paper's eq. 18 gives it.
    HalfTurn,
    /// Over a full turn, by the sign of an odd moment, for targets that are
    /// not centrally symmetric ([`crate::moments::CentralMoments::alpha_full_turn`]).
    FullTurn,
}

/// A servoing method: what the loop measures and how it inverts J.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Method {
    /// The paper's six features, with the tilt, the depth and alpha's
    /// range from these sources.
    Features { tilt: TiltSource, depth: DepthSource, alpha: AlphaRange },
    /// A form of the Tahri-Chaumette 2005 baseline: x_n, y_n, a_n, two
    /// invariants, alpha.
    Tahri(Variant),
}

/// A named method: its name on the command line and in files, its help
/// line and its colour in the figures (sRGB).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preset {
    pub name: &'static str,
    pub method: Method,
    pub help: &'static str,
    pub color: [u8; 3],
}

const fn features(tilt: TiltSource, depth: DepthSource, alpha: AlphaRange) -> Method {
    Method::Features { tilt, depth, alpha }
}

const fn tahri(interaction: Interaction, plane: PlaneChoice, invariants: InvariantChoice) -> Method {
    Method::Tahri(Variant { interaction, plane, invariants })
}

impl Method {
    /// The paper's: NN tilt, depth from the area, plane from both.
    pub const NN: Method = features(TiltSource::Estimator, DepthSource::Area, AlphaRange::HalfTurn);
    /// The paper's features with the depth fixed at Z_d and A = B = 0.
    pub const NN_CONSTANT_DEPTH: Method = features(TiltSource::Estimator, DepthSource::Constant, AlphaRange::HalfTurn);
    /// Ablation: NN tilt, the true plane.
    pub const NN_TRUE_DEPTH: Method = features(TiltSource::Estimator, DepthSource::Truth, AlphaRange::HalfTurn);
    /// Ablation: the true tilt, depth from the area.
    pub const TRUE_ANGLES: Method = features(TiltSource::Truth, DepthSource::Area, AlphaRange::HalfTurn);
    /// As `NN`, alpha over a full turn.
    pub const NN_FULL_TURN: Method = features(TiltSource::Estimator, DepthSource::Area, AlphaRange::FullTurn);
    /// Tahri-Chaumette 2005 as the paper ran it: current L, desired plane.
    pub const TAHRI2005: Method = tahri(Interaction::Current, PlaneChoice::Desired, InvariantChoice::Paper);

    /// Every preset's method, in the table's order (the order help lists them).
    pub const ALL: [Method; PRESETS.len()] = {
        let mut all = [Method::NN; PRESETS.len()];
        let mut k = 0;
        while k < PRESETS.len() {
            all[k] = PRESETS[k].method;
            k += 1;
        }
        all
    };

    /// The method's preset, if it has one.
    pub fn preset(self) -> Option<&'static Preset> {
        PRESETS.iter().find(|p| p.method == self)
    }

    /// The preset named `name`.
    pub fn from_name(name: &str) -> Option<Method> {
        PRESETS.iter().find(|p| p.name == name).map(|p| p.method)
    }

    /// The name on the command line and in files; `custom` for a
    /// combination that no preset names.
    pub fn name(self) -> &'static str {
        self.preset().map_or("custom", |p| p.name)
    }

    /// The method's colour in the figures; grey for a combination that no
    /// preset names.
    pub fn color(self) -> [u8; 3] {
        self.preset().map_or([127, 127, 127], |p| p.color)
    }

    /// Whether the method needs a tilt estimator.
    pub fn needs_estimator(self) -> bool {
        matches!(self, Method::Features { tilt: TiltSource::Estimator, .. })
    }

    /// Whether alpha runs over a full turn on targets that are not centrally
    /// symmetric: the `FullTurn` feature sets, and every form of the
    /// baseline, as ViSP's vpMomentCommon does with its reference
    /// third-order moments.
    pub fn full_turn_alpha(self) -> bool {
        matches!(self, Method::Features { alpha: AlphaRange::FullTurn, .. } | Method::Tahri(_))
    }

    /// Whether the method reads the truth of the simulation (an oracle
    /// ablation, not a method a real camera can run).
    pub fn is_oracle(self) -> bool {
        match self {
            Method::Features { tilt, depth, .. } => tilt == TiltSource::Truth || depth == DepthSource::Truth,
            Method::Tahri(v) => v.plane == PlaneChoice::True,
        }
    }

    /// The form of the Tahri-Chaumette baseline, for its methods.
    pub fn tahri(self) -> Option<Variant> {
        match self {
            Method::Tahri(v) => Some(v),
            Method::Features { .. } => None,
        }
    }

    /// How the method's law inverts J: every form of the Tahri-Chaumette
    /// baseline as ViSP's vpServo does (the pseudo-inverse without singular
    /// values below 1e-6 of the largest, [`Inverse::VISP`]), the paper's
    /// methods by J^-1 (eq. 29).
    pub fn inverse(self) -> Inverse {
        if self.tahri().is_some() { Inverse::VISP } else { Inverse::Exact }
    }
}

/// The method named by a string, for files and the command line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown method `{0}`: one of {names}", names = PRESETS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "))]
pub struct UnknownMethod(pub String);

impl TryFrom<String> for Method {
    type Error = UnknownMethod;

    fn try_from(name: String) -> Result<Self, Self::Error> {
        Method::from_name(&name).ok_or(UnknownMethod(name))
    }
}

impl From<Method> for String {
    fn from(m: Method) -> String {
        m.name().to_string()
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl crate::Named for Method {
    const ALL: &'static [Self] = &Method::ALL;

    fn name(self) -> &'static str {
        Method::name(self)
    }

    fn help(self) -> &'static str {
        self.preset().map_or("", |p| p.help)
    }
}

use AlphaRange::{FullTurn, HalfTurn};
use DepthSource::{Area, AreaTiltCorrected, Constant, Truth as TruePlane};
use Interaction::{Current, Desired as DesiredL, Mean};
use InvariantChoice::{Paper, Symmetric};
use PlaneChoice::{Desired as DesiredPlane, True};
use TiltSource::{Estimator, Truth as TrueTilt};

/// Every named method, in the order help lists them. The first six colours
/// are matplotlib's tab10, the rest its remaining entries and tab20's darks.
pub const PRESETS: [Preset; 14] = [
    Preset {
        name: "nn",
        method: features(Estimator, Area, HalfTurn),
        help: "the paper's: NN tilt, depth from the area, plane from both",
        color: [31, 119, 180],
    },
    Preset {
        name: "nn-tilt-depth",
        method: features(Estimator, AreaTiltCorrected, HalfTurn),
        help: "as nn, with the depth from the area corrected for the tilt",
        color: [214, 39, 40],
    },
    Preset {
        name: "nn-constant-depth",
        method: features(Estimator, Constant, HalfTurn),
        help: "the paper's features with the depth fixed at Z_d and A = B = 0",
        color: [44, 160, 44],
    },
    Preset {
        name: "tahri2005",
        method: tahri(Current, DesiredPlane, Paper),
        help: "Tahri-Chaumette 2005: x_n, y_n, a_n, the paper's two invariants, alpha; current L, desired plane; J^+ as ViSP's vpServo (every tahri2005 form)",
        color: [148, 103, 189],
    },
    Preset {
        name: "nn-true-depth",
        method: features(Estimator, TruePlane, HalfTurn),
        help: "ablation: NN tilt, the true plane from the simulation",
        color: [255, 127, 14],
    },
    Preset {
        name: "true-angles",
        method: features(TrueTilt, Area, HalfTurn),
        help: "ablation: the true tilt angles, depth from the area",
        color: [23, 190, 207],
    },
    Preset {
        name: "tahri2005-desired",
        method: tahri(DesiredL, DesiredPlane, Paper),
        help: "tahri2005 with the constant L* of the desired view ([5]'s experiments)",
        color: [140, 86, 75],
    },
    Preset {
        name: "tahri2005-mean",
        method: tahri(Mean, DesiredPlane, Paper),
        help: "tahri2005 with (L + L*)/2, L on the desired plane",
        color: [227, 119, 194],
    },
    Preset {
        name: "tahri2005-true-plane",
        method: tahri(Current, True, Paper),
        help: "ablation: tahri2005 with the true plane in L (as ViSP's examples)",
        color: [127, 127, 127],
    },
    Preset {
        name: "tahri2005-sxsy",
        method: tahri(Current, DesiredPlane, Symmetric),
        help: "tahri2005 with S_x, S_y ([5]'s invariants for centrally symmetric objects)",
        color: [188, 189, 34],
    },
    Preset {
        name: "tahri2005-sxsy-desired",
        method: tahri(DesiredL, DesiredPlane, Symmetric),
        help: "tahri2005-sxsy with the constant L*",
        color: [57, 59, 121],
    },
    Preset {
        name: "tahri2005-sxsy-mean",
        method: tahri(Mean, DesiredPlane, Symmetric),
        help: "tahri2005-sxsy with (L + L*)/2",
        color: [99, 121, 57],
    },
    Preset {
        name: "tahri2005-sxsy-true-plane",
        method: tahri(Current, True, Symmetric),
        help: "ablation: tahri2005-sxsy with the true plane in L",
        color: [140, 109, 49],
    },
    Preset {
        name: "nn-full-turn",
        method: features(Estimator, Area, FullTurn),
        help: "as nn, with alpha over a full turn (sign of an odd moment) for targets without central symmetry",
        color: [132, 60, 57],
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_parses_back_to_its_method() {
        for p in &PRESETS {
            assert_eq!(Method::from_name(p.name), Some(p.method), "{}", p.name);
            assert_eq!(p.method.name(), p.name);
            let json = serde_json::to_string(&p.method).unwrap();
            assert_eq!(json, format!("\"{}\"", p.name));
            assert_eq!(serde_json::from_str::<Method>(&json).unwrap(), p.method);
        }
        assert!(serde_json::from_str::<Method>("\"nn-typo\"").unwrap_err().to_string().contains("unknown method `nn-typo`"));
    }

    #[test]
    fn presets_are_distinct_in_name_method_and_colour() {
        for (i, a) in PRESETS.iter().enumerate() {
            for b in &PRESETS[i + 1..] {
                assert_ne!(a.name, b.name);
                assert_ne!(a.method, b.method, "{} and {}", a.name, b.name);
                assert_ne!(a.color, b.color, "{} and {}", a.name, b.name);
            }
        }
    }

    #[test]
    fn the_oracles_are_the_ablations_that_read_the_truth() {
        let oracles: Vec<&str> = PRESETS.iter().filter(|p| p.method.is_oracle()).map(|p| p.name).collect();
        assert_eq!(oracles, ["nn-true-depth", "true-angles", "tahri2005-true-plane", "tahri2005-sxsy-true-plane"]);
        let estimated: Vec<&str> = PRESETS.iter().filter(|p| p.method.needs_estimator()).map(|p| p.name).collect();
        assert_eq!(estimated, ["nn", "nn-tilt-depth", "nn-constant-depth", "nn-true-depth", "nn-full-turn"]);
    }
}
