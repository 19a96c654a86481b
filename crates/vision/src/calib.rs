//! Calibration files the field uses, read into intrinsics and Brown-Conrady
//! distortion: a ROS `sensor_msgs/CameraInfo` YAML (as `camera_calibration`
//! and `camera_info_manager` write it), an OpenCV `FileStorage` YAML
//! (`%YAML:1.0`, `!!opencv-matrix`, as `calibrateCamera`'s samples write it)
//! and an OpenCV `FileStorage` XML (`<opencv_storage>`, matrices with
//! `type_id="opencv-matrix"`); and the camera_info YAML of a camera, written.
//!
//! YAML is parsed by `yaml-rust2` (YAML 1.2; OpenCV's own `%YAML:1.0`
//! directive, which no YAML parser takes, is dropped first, and the
//! `!!opencv-matrix` tag is ignored), XML by `roxmltree`. The keys are the
//! same in the three formats: `image_width`, `image_height`, `camera_matrix`
//! (3 x 3, row-major `data`) and `distortion_coefficients` (k1, k2, p1, p2
//! [, k3 [, ...]]); ROS's `distortion_model` must be `plumb_bob` or
//! `rational_polynomial` with zero rational terms, and OpenCV's
//! `fisheye_model`, where present, 0.
//!
//! Pixel conventions agree: OpenCV's and ROS's principal point (c_x, c_y) is
//! in pixel-centre coordinates (pixel (0, 0) centred at (0, 0)), as this
//! project's (u0, v0).

use crate::lens::Distortion;
use moment_servo_core::camera::{CameraError, Intrinsics};
use std::path::Path;
use thiserror::Error;
use yaml_rust2::{Yaml, YamlLoader};

/// Why a calibration file could not be read into a [`Calibration`]; each
/// names the key (YAML, in backquotes) or element (XML, in angle brackets)
/// at fault.
#[derive(Debug, Error)]
pub enum CalibError {
    /// The text does not parse as YAML.
    #[error("not YAML: {0}")]
    Yaml(String),
    /// The YAML text holds no document.
    #[error("an empty YAML file")]
    EmptyYaml,
    /// The YAML document is not a mapping of keys (a list, a scalar).
    #[error("the YAML file is not a mapping of keys")]
    NotMapping,
    /// A YAML key the calibration needs is missing.
    #[error("no `{0}`")]
    MissingKey(String),
    /// A YAML value that must be a number is not one (a quoted string, a list).
    #[error("`{key}` is not a number: {value}")]
    NotNumber { key: String, value: String },
    /// A YAML matrix is neither a mapping with `data` nor a list.
    #[error("`{0}` is neither a matrix (rows, cols, data) nor a list of numbers")]
    NotMatrix(String),
    /// A YAML matrix mapping without its list `data`.
    #[error("`{0}` has no list of numbers `data`")]
    NoData(String),
    /// An element (1-based) of a YAML matrix is not a number.
    #[error("`{key}` element {index} is not a number: {value}")]
    NotNumberElement { key: String, index: usize, value: String },
    /// `distortion_model` is not a string.
    #[error("`distortion_model` is not a name: {0}")]
    ModelNotName(String),
    /// The text does not parse as XML.
    #[error("not XML: {0}")]
    Xml(String),
    /// The XML root element is not OpenCV's `<opencv_storage>`.
    #[error("the XML root is <{0}>, not OpenCV's <opencv_storage>")]
    XmlRoot(String),
    /// An XML element the calibration needs is missing.
    #[error("no <{0}>")]
    MissingElement(String),
    /// An XML element's text (or a word of it) is not a number.
    #[error("<{element}> `{text}` is not a number")]
    XmlNotNumber { element: String, text: String },
    /// An XML matrix whose `type_id` is not `opencv-matrix`.
    #[error("<{element}> has type_id `{type_id}`, not opencv-matrix")]
    XmlType { element: String, type_id: String },
    /// An XML matrix without its `<data>`.
    #[error("<{0}> has no <data>")]
    XmlNoData(String),
    /// A matrix's stated `rows` or `cols` is not the size it must have.
    #[error("`{key}.{field}` is {got}, expected {want}")]
    Dimension { key: String, field: &'static str, got: f64, want: usize },
    /// A matrix's element count disagrees with its stated rows x cols.
    #[error("`{key}` has {count} numbers, but rows x cols = {rows} x {cols}")]
    Shape { key: String, count: usize, rows: f64, cols: f64 },
    /// A matrix has not the number of elements it must have.
    #[error("`{key}` has {count} numbers, expected {want}")]
    Count { key: String, count: usize, want: usize },
    /// The image size is not a positive whole number of pixels.
    #[error("image size {width} x {height} is not a positive whole number of pixels")]
    ImageSize { width: f64, height: f64 },
    /// K has a skew term, which the camera model lacks.
    #[error("camera_matrix has a skew of {0}: not supported")]
    Skew(f64),
    /// K's last rows are not those of a pinhole camera.
    #[error("camera_matrix's last rows are not [0 fy cy; 0 0 1]: {0:?}")]
    LastRows(Vec<f64>),
    /// A `distortion_model` other than `plumb_bob` (or `rational_polynomial`
    /// with zero rational terms).
    #[error("distortion_model `{0}`: only plumb_bob (k1, k2, p1, p2, k3) is supported")]
    Model(String),
    /// OpenCV's `fisheye_model` is set.
    #[error("fisheye_model is set: only the plumb_bob model (k1, k2, p1, p2, k3) is supported")]
    Fisheye,
    /// The intrinsics read are not a camera's (a zero or non-finite figure).
    #[error(transparent)]
    Intrinsics(CameraError),
    /// The distortion coefficients are not plumb_bob's.
    #[error(transparent)]
    Distortion(#[from] crate::lens::DistortionError),
}

/// A camera's calibration: intrinsics and distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    pub intrinsics: Intrinsics,
    pub distortion: Distortion,
}

/// What a calibration needs, whatever the file's format: the image size, K
/// row-major, the distortion coefficients, the distortion model's name where
/// the file gives one and OpenCV's fisheye flag.
struct Fields {
    width: f64,
    height: f64,
    k: Vec<f64>,
    d: Vec<f64>,
    model: Option<String>,
    fisheye: Option<f64>,
}

/// A YAML number: an integer or a float scalar (a quoted string is not one).
fn yaml_number(y: &Yaml) -> Option<f64> {
    match y {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(_) => y.as_f64(),
        _ => None,
    }
}

/// The numbers of a YAML matrix: a mapping with `data` (and optional `rows`,
/// `cols`, checked against `rows` x `cols` where those are not 0), or a plain
/// sequence.
fn yaml_matrix(root: &Yaml, key: &str, rows: usize, cols: usize) -> Result<Vec<f64>, CalibError> {
    let node = &root[key];
    let seq = match node {
        Yaml::BadValue => return Err(CalibError::MissingKey(key.into())),
        Yaml::Array(_) => node,
        Yaml::Hash(_) => &node["data"],
        _ => return Err(CalibError::NotMatrix(key.into())),
    };
    let data = seq
        .as_vec()
        .ok_or_else(|| CalibError::NoData(key.into()))?
        .iter()
        .enumerate()
        .map(|(i, y)| yaml_number(y).ok_or_else(|| CalibError::NotNumberElement { key: key.into(), index: i + 1, value: format!("{y:?}") }))
        .collect::<Result<Vec<f64>, CalibError>>()?;
    let dims = [("rows", &node["rows"]), ("cols", &node["cols"])].map(|(f, y)| (f, yaml_number(y)));
    check_matrix(key, &data, dims, rows, cols)?;
    Ok(data)
}

/// Checks a matrix's stated `rows`, `cols` (where the file gives them) and its
/// element count against the expected rows x cols (0: any).
fn check_matrix(key: &str, data: &[f64], dims: [(&'static str, Option<f64>); 2], rows: usize, cols: usize) -> Result<(), CalibError> {
    let stated: Vec<f64> = dims.iter().filter_map(|d| d.1).collect();
    for ((field, n), want) in dims.iter().zip([rows, cols]) {
        if let Some(n) = n
            && want > 0
            && *n != want as f64
        {
            return Err(CalibError::Dimension { key: key.into(), field, got: *n, want });
        }
    }
    if stated.len() == 2 && stated[0] * stated[1] != data.len() as f64 {
        return Err(CalibError::Shape { key: key.into(), count: data.len(), rows: stated[0], cols: stated[1] });
    }
    if rows * cols > 0 && data.len() != rows * cols {
        return Err(CalibError::Count { key: key.into(), count: data.len(), want: rows * cols });
    }
    Ok(())
}

/// The first child element of `n` named `k`.
fn xml_child<'a, 'i>(n: roxmltree::Node<'a, 'i>, k: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children().find(|c| c.is_element() && c.tag_name().name() == k)
}

impl Fields {
    fn from_yaml(text: &str) -> Result<Self, CalibError> {
        // OpenCV writes `%YAML:1.0`, which is not a YAML directive (`%YAML 1.x`).
        let text = match text.strip_prefix("%YAML:1.0") {
            Some(rest) => rest,
            None => text,
        };
        let docs = YamlLoader::load_from_str(text).map_err(|e| CalibError::Yaml(e.to_string()))?;
        let root = docs.first().ok_or(CalibError::EmptyYaml)?;
        if root.as_hash().is_none() {
            return Err(CalibError::NotMapping);
        }
        let num = |k: &str| match &root[k] {
            Yaml::BadValue => Err(CalibError::MissingKey(k.into())),
            y => yaml_number(y).ok_or_else(|| CalibError::NotNumber { key: k.into(), value: format!("{y:?}") }),
        };
        let (width, height, k) = (num("image_width")?, num("image_height")?, yaml_matrix(root, "camera_matrix", 3, 3)?);
        let d = match &root["distortion_coefficients"] {
            Yaml::BadValue if !root["dist_coeffs"].is_badvalue() => yaml_matrix(root, "dist_coeffs", 0, 0)?,
            _ => yaml_matrix(root, "distortion_coefficients", 0, 0)?,
        };
        let model = match &root["distortion_model"] {
            Yaml::BadValue => None,
            Yaml::String(s) => Some(s.clone()),
            y => return Err(CalibError::ModelNotName(format!("{y:?}"))),
        };
        Ok(Self { width, height, k, d, model, fisheye: yaml_number(&root["fisheye_model"]) })
    }

    fn from_xml(text: &str) -> Result<Self, CalibError> {
        let doc = roxmltree::Document::parse(text).map_err(|e| CalibError::Xml(e.to_string()))?;
        let root = doc.root_element();
        if root.tag_name().name() != "opencv_storage" {
            return Err(CalibError::XmlRoot(root.tag_name().name().into()));
        }
        let child = xml_child;
        let text_of = |n: roxmltree::Node<'_, '_>| n.text().unwrap_or("").trim().to_string();
        let parse = |k: &str, s: &str| s.parse::<f64>().map_err(|_| CalibError::XmlNotNumber { element: k.into(), text: s.into() });
        let num = |k: &str| -> Result<f64, CalibError> {
            let n = child(root, k).ok_or_else(|| CalibError::MissingElement(k.into()))?;
            parse(k, &text_of(n))
        };
        let matrix = |k: &str, rows: usize, cols: usize| -> Result<Vec<f64>, CalibError> {
            let n = child(root, k).ok_or_else(|| CalibError::MissingElement(k.into()))?;
            if let Some(t) = n.attribute("type_id")
                && t != "opencv-matrix"
            {
                return Err(CalibError::XmlType { element: k.into(), type_id: t.into() });
            }
            let data = child(n, "data").ok_or_else(|| CalibError::XmlNoData(k.into()))?;
            let v = text_of(data).split_whitespace().map(|s| parse(k, s)).collect::<Result<Vec<f64>, CalibError>>()?;
            let dim =
                |f: &str| -> Result<Option<f64>, CalibError> { child(n, f).map(|c| parse(&format!("{k}.{f}"), &text_of(c))).transpose() };
            check_matrix(k, &v, [("rows", dim("rows")?), ("cols", dim("cols")?)], rows, cols)?;
            Ok(v)
        };
        let fisheye = child(root, "fisheye_model").map(|n| parse("fisheye_model", &text_of(n))).transpose()?;
        Ok(Self {
            width: num("image_width")?,
            height: num("image_height")?,
            k: matrix("camera_matrix", 3, 3)?,
            d: matrix("distortion_coefficients", 0, 0)?,
            model: None,
            fisheye,
        })
    }

    fn calibration(self) -> Result<Calibration, CalibError> {
        let (width, height) = (self.width, self.height);
        if !(width >= 1.0
            && height >= 1.0
            && width.fract() == 0.0
            && height.fract() == 0.0
            && width <= u32::MAX as f64
            && height <= u32::MAX as f64)
        {
            return Err(CalibError::ImageSize { width, height });
        }
        let k = &self.k;
        if k[1] != 0.0 {
            return Err(CalibError::Skew(k[1]));
        }
        if [k[3], k[6], k[7]] != [0.0; 3] || k[8] != 1.0 {
            return Err(CalibError::LastRows(k[3..].to_vec()));
        }
        if let Some(model) = &self.model
            && !matches!(model.as_str(), "plumb_bob" | "rational_polynomial")
        {
            return Err(CalibError::Model(model.clone()));
        }
        if let Some(f) = self.fisheye
            && f != 0.0
        {
            return Err(CalibError::Fisheye);
        }
        let intrinsics = Intrinsics { width: width as u32, height: height as u32, px: k[0], py: k[4], u0: k[2], v0: k[5] };
        intrinsics.validate().map_err(CalibError::Intrinsics)?;
        Ok(Calibration { intrinsics, distortion: Distortion::from_opencv(&self.d)? })
    }
}

impl Calibration {
    /// Reads a ROS camera_info YAML or an OpenCV FileStorage YAML (module doc).
    pub fn from_yaml(text: &str) -> Result<Self, CalibError> {
        Fields::from_yaml(text)?.calibration()
    }

    /// Reads an OpenCV FileStorage XML (module doc).
    pub fn from_xml(text: &str) -> Result<Self, CalibError> {
        Fields::from_xml(text)?.calibration()
    }

    /// Reads either format, XML when the text starts with `<`.
    pub fn from_text(text: &str) -> Result<Self, CalibError> {
        if text.trim_start().starts_with('<') { Self::from_xml(text) } else { Self::from_yaml(text) }
    }

    /// Reads a calibration file (any format of the module doc).
    pub fn from_file(path: &Path) -> Result<Self, CameraError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CameraError::Io { path: shown.clone(), source })?;
        Self::from_text(&text).map_err(|e| CameraError::Parse { path: shown, message: e.to_string() })
    }
    /// The ROS camera_info YAML of this calibration (`camera_calibration`'s
    /// layout): K = [px 0 u0; 0 py v0; 0 0 1], D = (k1, k2, p1, p2, k3)
    /// `plumb_bob`, R = I, P = [K | 0].
    pub fn to_camera_info_yaml(&self, camera_name: &str) -> String {
        let c = &self.intrinsics;
        let d = self.distortion.to_opencv();
        let f = |v: &[f64]| v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", ");
        format!(
            "image_width: {}\nimage_height: {}\ncamera_name: {camera_name}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\n\
             distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\n\
             rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
             projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            c.width,
            c.height,
            f(&[c.px, 0.0, c.u0, 0.0, c.py, c.v0, 0.0, 0.0, 1.0]),
            f(&d),
            f(&[c.px, 0.0, c.u0, 0.0, 0.0, c.py, c.v0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OST: &str = include_str!("../tests/data/calib/ost.yaml");
    const INFO: &str = include_str!("../tests/data/calib/camera_info_manager.yaml");
    const CV_YAML: &str = include_str!("../tests/data/calib/opencv_calibration.yml");
    const CV_XML: &str = include_str!("../tests/data/calib/opencv_calibration.xml");

    fn want() -> Calibration {
        Calibration {
            intrinsics: Intrinsics { width: 656, height: 494, px: 1081.50713, py: 1080.93741, u0: 327.21548, v0: 246.80133 },
            distortion: Distortion { k1: -0.120372, k2: 0.079863, p1: 0.001025, p2: -0.000504, k3: 0.0 },
        }
    }

    #[test]
    fn reads_every_format_alike() {
        for (name, text) in [("ost", OST), ("camera_info_manager", INFO), ("opencv yaml", CV_YAML), ("opencv xml", CV_XML)] {
            let c = Calibration::from_text(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            let w = want();
            assert_eq!((c.intrinsics.width, c.intrinsics.height), (656, 494), "{name}");
            let (a, b) = (c.intrinsics, w.intrinsics);
            for (x, y) in [(a.px, b.px), (a.py, b.py), (a.u0, b.u0), (a.v0, b.v0)] {
                assert!((x - y).abs() < 1e-9, "{name}: {x} vs {y}");
            }
            for (x, y) in c.distortion.to_opencv().iter().zip(w.distortion.to_opencv()) {
                assert!((x - y).abs() < 1e-12, "{name}: {x} vs {y}");
            }
        }
        assert_eq!(Calibration::from_yaml(OST).unwrap(), want());
        assert_eq!(Calibration::from_xml(CV_XML).unwrap(), Calibration::from_yaml(CV_YAML).unwrap());
    }

    #[test]
    fn camera_info_round_trips() {
        let a = want();
        let text = a.to_camera_info_yaml("sim");
        assert_eq!(Calibration::from_yaml(&text).unwrap(), a);
        assert!(text.contains("distortion_model: plumb_bob"));
    }

    #[test]
    fn bad_files_say_why() {
        let yaml = |t: String| Calibration::from_yaml(&t);
        let xml = |t: String| Calibration::from_xml(&t);
        // (the result of a bad file, what its error must name)
        let cases: [(Result<Calibration, CalibError>, &[&str]); 15] = [
            (yaml("image_width: 656\n".into()), &["image_height"]),
            (yaml(OST.replace("plumb_bob", "equidistant")), &["equidistant"]),
            (yaml(INFO.replace("[1081.50713, 0, 327.21548, 0, 1080.93741, 246.80133, 0, 0, 1]", "[1, 2, 3]")), &["camera_matrix"]),
            (yaml("camera_matrix: [1, 2".into()), &["not YAML"]),
            (yaml(INFO.replace("image_width: 656", "image_width: \"656\"")), &["image_width"]),
            (yaml(CV_YAML.replace("fisheye_model: 0", "fisheye_model: 1")), &["fisheye"]),
            (yaml(CV_YAML.replace("rows: 5", "rows: 4")), &["distortion_coefficients"]),
            (yaml(OST.replace("0.079863", "nope")), &["`distortion_coefficients` element 2"]),
            (yaml("- 1\n- 2\n".into()), &["mapping"]),
            (xml(CV_XML.replace("</opencv_storage>", "")), &["not XML"]),
            (xml(CV_XML.replace("opencv_storage", "storage")), &["opencv_storage"]),
            (xml(CV_XML.replace("1.0809374100000000e+03", "x")), &["camera_matrix", "`x`"]),
            (xml(CV_XML.replace("<image_height>494</image_height>", "")), &["image_height"]),
            (xml(CV_XML.replace(" 0. 0. 1.</data>", " 0. 1.</data>")), &["camera_matrix"]),
            (xml(CV_XML.replace("<fisheye_model>0", "<fisheye_model>1")), &["fisheye"]),
        ];
        for (k, (r, names)) in cases.into_iter().enumerate() {
            let e = r.expect_err(&format!("case {k} is refused")).to_string();
            assert!(names.iter().all(|n| e.contains(n)), "case {k}: {e} does not name {names:?}");
        }
        assert!(matches!(Calibration::from_file(Path::new("/nonexistent/calib.yaml")), Err(CameraError::Io { .. })));
    }
}
