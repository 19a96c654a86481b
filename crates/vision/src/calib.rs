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
use yaml_rust2::{Yaml, YamlLoader};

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
fn yaml_matrix(root: &Yaml, key: &str, rows: usize, cols: usize) -> Result<Vec<f64>, String> {
    let node = &root[key];
    let seq = match node {
        Yaml::BadValue => return Err(format!("no `{key}`")),
        Yaml::Array(_) => node,
        Yaml::Hash(_) => &node["data"],
        _ => return Err(format!("`{key}` is neither a matrix (rows, cols, data) nor a list of numbers")),
    };
    let data = seq
        .as_vec()
        .ok_or_else(|| format!("`{key}` has no list of numbers `data`"))?
        .iter()
        .enumerate()
        .map(|(i, y)| yaml_number(y).ok_or_else(|| format!("`{key}` element {} is not a number: {y:?}", i + 1)))
        .collect::<Result<Vec<f64>, String>>()?;
    let dims = [("rows", &node["rows"]), ("cols", &node["cols"])].map(|(f, y)| (f, yaml_number(y)));
    check_matrix(key, &data, dims, rows, cols)?;
    Ok(data)
}

/// Checks a matrix's stated `rows`, `cols` (where the file gives them) and its
/// element count against the expected rows x cols (0: any).
fn check_matrix(key: &str, data: &[f64], dims: [(&str, Option<f64>); 2], rows: usize, cols: usize) -> Result<(), String> {
    let stated: Vec<f64> = dims.iter().filter_map(|d| d.1).collect();
    for ((field, n), want) in dims.iter().zip([rows, cols]) {
        if let Some(n) = n
            && want > 0
            && *n != want as f64
        {
            return Err(format!("`{key}.{field}` is {n}, expected {want}"));
        }
    }
    if stated.len() == 2 && stated[0] * stated[1] != data.len() as f64 {
        return Err(format!("`{key}` has {} numbers, but rows x cols = {} x {}", data.len(), stated[0], stated[1]));
    }
    if rows * cols > 0 && data.len() != rows * cols {
        return Err(format!("`{key}` has {} numbers, expected {}", data.len(), rows * cols));
    }
    Ok(())
}

/// The first child element of `n` named `k`.
fn xml_child<'a, 'i>(n: roxmltree::Node<'a, 'i>, k: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children().find(|c| c.is_element() && c.tag_name().name() == k)
}

impl Fields {
    fn from_yaml(text: &str) -> Result<Self, String> {
        // OpenCV writes `%YAML:1.0`, which is not a YAML directive (`%YAML 1.x`).
        let text = match text.strip_prefix("%YAML:1.0") {
            Some(rest) => rest,
            None => text,
        };
        let docs = YamlLoader::load_from_str(text).map_err(|e| format!("not YAML: {e}"))?;
        let root = docs.first().ok_or("an empty YAML file")?;
        if root.as_hash().is_none() {
            return Err("the YAML file is not a mapping of keys".into());
        }
        let num = |k: &str| match &root[k] {
            Yaml::BadValue => Err(format!("no `{k}`")),
            y => yaml_number(y).ok_or_else(|| format!("`{k}` is not a number: {y:?}")),
        };
        let (width, height, k) = (num("image_width")?, num("image_height")?, yaml_matrix(root, "camera_matrix", 3, 3)?);
        let d = match &root["distortion_coefficients"] {
            Yaml::BadValue if !root["dist_coeffs"].is_badvalue() => yaml_matrix(root, "dist_coeffs", 0, 0)?,
            _ => yaml_matrix(root, "distortion_coefficients", 0, 0)?,
        };
        let model = match &root["distortion_model"] {
            Yaml::BadValue => None,
            Yaml::String(s) => Some(s.clone()),
            y => return Err(format!("`distortion_model` is not a name: {y:?}")),
        };
        Ok(Self { width, height, k, d, model, fisheye: yaml_number(&root["fisheye_model"]) })
    }

    fn from_xml(text: &str) -> Result<Self, String> {
        let doc = roxmltree::Document::parse(text).map_err(|e| format!("not XML: {e}"))?;
        let root = doc.root_element();
        if root.tag_name().name() != "opencv_storage" {
            return Err(format!("the XML root is <{}>, not OpenCV's <opencv_storage>", root.tag_name().name()));
        }
        let child = xml_child;
        let text_of = |n: roxmltree::Node<'_, '_>| n.text().unwrap_or("").trim().to_string();
        let parse = |k: &str, s: &str| s.parse::<f64>().map_err(|_| format!("<{k}> `{s}` is not a number"));
        let num = |k: &str| -> Result<f64, String> {
            let n = child(root, k).ok_or_else(|| format!("no <{k}>"))?;
            parse(k, &text_of(n))
        };
        let matrix = |k: &str, rows: usize, cols: usize| -> Result<Vec<f64>, String> {
            let n = child(root, k).ok_or_else(|| format!("no <{k}>"))?;
            if let Some(t) = n.attribute("type_id")
                && t != "opencv-matrix"
            {
                return Err(format!("<{k}> has type_id `{t}`, not opencv-matrix"));
            }
            let data = child(n, "data").ok_or_else(|| format!("<{k}> has no <data>"))?;
            let v = text_of(data).split_whitespace().map(|s| parse(k, s)).collect::<Result<Vec<f64>, String>>()?;
            let dim = |f: &str| -> Result<Option<f64>, String> { child(n, f).map(|c| parse(&format!("{k}.{f}"), &text_of(c))).transpose() };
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

    fn calibration(self) -> Result<Calibration, String> {
        let (width, height) = (self.width, self.height);
        if !(width >= 1.0
            && height >= 1.0
            && width.fract() == 0.0
            && height.fract() == 0.0
            && width <= u32::MAX as f64
            && height <= u32::MAX as f64)
        {
            return Err(format!("image size {width} x {height} is not a positive whole number of pixels"));
        }
        let k = &self.k;
        if k[1] != 0.0 {
            return Err(format!("camera_matrix has a skew of {}: not supported", k[1]));
        }
        if [k[3], k[6], k[7]] != [0.0; 3] || k[8] != 1.0 {
            return Err(format!("camera_matrix's last rows are not [0 fy cy; 0 0 1]: {:?}", &k[3..]));
        }
        if let Some(model) = &self.model
            && !matches!(model.as_str(), "plumb_bob" | "rational_polynomial")
        {
            return Err(format!("distortion_model `{model}`: only plumb_bob (k1, k2, p1, p2, k3) is supported"));
        }
        if let Some(f) = self.fisheye
            && f != 0.0
        {
            return Err("fisheye_model is set: only the plumb_bob model (k1, k2, p1, p2, k3) is supported".into());
        }
        let intrinsics = Intrinsics { width: width as u32, height: height as u32, px: k[0], py: k[4], u0: k[2], v0: k[5] };
        intrinsics.validate().map_err(|e| e.to_string())?;
        Ok(Calibration { intrinsics, distortion: Distortion::from_opencv(&self.d)? })
    }
}

impl Calibration {
    /// Reads a ROS camera_info YAML or an OpenCV FileStorage YAML (module doc).
    pub fn from_yaml(text: &str) -> Result<Self, String> {
        Fields::from_yaml(text)?.calibration()
    }

    /// Reads an OpenCV FileStorage XML (module doc).
    pub fn from_xml(text: &str) -> Result<Self, String> {
        Fields::from_xml(text)?.calibration()
    }

    /// Reads either format, XML when the text starts with `<`.
    pub fn from_text(text: &str) -> Result<Self, String> {
        if text.trim_start().starts_with('<') { Self::from_xml(text) } else { Self::from_yaml(text) }
    }

    /// Reads a calibration file (any format of the module doc).
    pub fn from_file(path: &Path) -> Result<Self, CameraError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CameraError::Io { path: shown.clone(), source })?;
        Self::from_text(&text).map_err(|message| CameraError::Parse { path: shown, message })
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
        let cases: [(Result<Calibration, String>, &[&str]); 15] = [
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
            let e = r.expect_err(&format!("case {k} is refused"));
            assert!(names.iter().all(|n| e.contains(n)), "case {k}: {e} does not name {names:?}");
        }
        assert!(matches!(Calibration::from_file(Path::new("/nonexistent/calib.yaml")), Err(CameraError::Io { .. })));
    }
}
