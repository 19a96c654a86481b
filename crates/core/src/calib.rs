//! Calibration files the field uses: ROS `sensor_msgs/CameraInfo` YAML (as
//! `camera_calibration` writes it) and OpenCV `FileStorage` YAML
//! (`!!opencv-matrix`, as `calibrateCamera` samples write it), read into
//! intrinsics and Brown-Conrady distortion; and the camera_info YAML of a
//! camera, written.
//!
//! Both are read by one small reader of the YAML these tools write: block
//! mappings by indentation, flow sequences `[...]` and flow mappings `{...}`
//! (over several lines), plain and quoted scalars, comments, the `%YAML:1.0`
//! directive and tags (ignored). Anchors, aliases and block sequences are
//! not part of either format.
//!
//! Pixel conventions agree: OpenCV's and ROS's principal point (c_x, c_y) is
//! in pixel-centre coordinates (pixel (0, 0) centred at (0, 0)), as this
//! project's (u0, v0).

use crate::camera::{CameraError, Intrinsics};
use crate::lens::Distortion;
use std::path::Path;

/// A parsed YAML node of the subset.
#[derive(Debug, Clone, PartialEq)]
enum Node {
    Scalar(String),
    Seq(Vec<Node>),
    Map(Vec<(String, Node)>),
}

impl Node {
    fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    fn number(&self) -> Option<f64> {
        match self {
            Node::Scalar(s) => s.trim().parse().ok(),
            _ => None,
        }
    }

    fn numbers(&self) -> Option<Vec<f64>> {
        match self {
            Node::Seq(v) => v.iter().map(Node::number).collect(),
            _ => None,
        }
    }
}

/// Strips a comment (a `#` outside quotes, at the start or after a space).
fn strip_comment(line: &str) -> &str {
    let (mut sq, mut dq, mut prev) = (false, false, ' ');
    for (i, c) in line.char_indices() {
        match c {
            '\'' if !dq => sq = !sq,
            '"' if !sq => dq = !dq,
            '#' if !sq && !dq && prev.is_whitespace() => return &line[..i],
            _ => {}
        }
        prev = c;
    }
    line
}

/// Removes `!!tag` and `!tag` tokens outside quotes.
fn strip_tags(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut it = s.chars().peekable();
    let (mut sq, mut dq) = (false, false);
    while let Some(c) = it.next() {
        match c {
            '\'' if !dq => sq = !sq,
            '"' if !sq => dq = !dq,
            '!' if !sq && !dq => {
                while it.peek().is_some_and(|c| !c.is_whitespace() && *c != ',' && *c != ']' && *c != '}') {
                    it.next();
                }
                continue;
            }
            _ => {}
        }
        out.push(c);
    }
    out
}

/// Parses a flow value: `[a, b]`, `{k: v}` or a scalar.
fn parse_flow(s: &str) -> Result<Node, String> {
    let mut chars: Vec<char> = s.trim().chars().collect();
    chars.push('\0');
    let mut pos = 0;
    let node = flow_value(&chars, &mut pos)?;
    skip_ws(&chars, &mut pos);
    if chars[pos] != '\0' {
        return Err(format!("unexpected `{}` after a value in `{}`", chars[pos], s.trim()));
    }
    Ok(node)
}

fn skip_ws(c: &[char], pos: &mut usize) {
    while c[*pos] != '\0' && c[*pos].is_whitespace() {
        *pos += 1;
    }
}

fn flow_scalar(c: &[char], pos: &mut usize, stops: &[char]) -> Result<String, String> {
    skip_ws(c, pos);
    if c[*pos] == '"' || c[*pos] == '\'' {
        let q = c[*pos];
        *pos += 1;
        let start = *pos;
        while c[*pos] != q {
            if c[*pos] == '\0' {
                return Err("an unterminated quoted string".into());
            }
            *pos += 1;
        }
        let s: String = c[start..*pos].iter().collect();
        *pos += 1;
        return Ok(s);
    }
    let start = *pos;
    while c[*pos] != '\0' && !stops.contains(&c[*pos]) {
        // `key: value` inside a flow map: the colon needs a space after it.
        if c[*pos] == ':' && stops.contains(&':') && (c[*pos + 1].is_whitespace() || c[*pos + 1] == '\0') {
            break;
        }
        *pos += 1;
    }
    Ok(c[start..*pos].iter().collect::<String>().trim().to_string())
}

fn flow_value(c: &[char], pos: &mut usize) -> Result<Node, String> {
    skip_ws(c, pos);
    match c[*pos] {
        '[' => {
            *pos += 1;
            let mut v = Vec::new();
            loop {
                skip_ws(c, pos);
                if c[*pos] == ']' {
                    *pos += 1;
                    return Ok(Node::Seq(v));
                }
                v.push(if matches!(c[*pos], '[' | '{') { flow_value(c, pos)? } else { Node::Scalar(flow_scalar(c, pos, &[',', ']'])?) });
                skip_ws(c, pos);
                match c[*pos] {
                    ',' => *pos += 1,
                    ']' => {}
                    x => return Err(format!("expected `,` or `]` in a sequence, found `{x}`")),
                }
            }
        }
        '{' => {
            *pos += 1;
            let mut m = Vec::new();
            loop {
                skip_ws(c, pos);
                if c[*pos] == '}' {
                    *pos += 1;
                    return Ok(Node::Map(m));
                }
                let k = flow_scalar(c, pos, &[':', ',', '}'])?;
                skip_ws(c, pos);
                if c[*pos] != ':' {
                    return Err(format!("expected `:` after key `{k}`"));
                }
                *pos += 1;
                skip_ws(c, pos);
                let v = if matches!(c[*pos], '[' | '{') { flow_value(c, pos)? } else { Node::Scalar(flow_scalar(c, pos, &[',', '}'])?) };
                m.push((k, v));
                skip_ws(c, pos);
                match c[*pos] {
                    ',' => *pos += 1,
                    '}' => {}
                    x => return Err(format!("expected `,` or `}}` in a mapping, found `{x}`")),
                }
            }
        }
        _ => Ok(Node::Scalar(flow_scalar(c, pos, &[])?)),
    }
}

/// Parses the YAML subset of the module doc into a mapping.
fn parse_yaml(text: &str) -> Result<Node, String> {
    // Logical lines: comments and directives dropped, open brackets joined.
    let mut lines: Vec<(usize, String)> = Vec::new();
    let mut pending: Option<(usize, String, i32)> = None;
    for raw in text.lines() {
        let l = strip_tags(strip_comment(raw));
        if pending.is_none() && (l.trim().is_empty() || l.trim_start().starts_with('%') || l.trim() == "---" || l.trim() == "...") {
            continue;
        }
        let depth: i32 = l
            .chars()
            .map(|c| match c {
                '[' | '{' => 1,
                ']' | '}' => -1,
                _ => 0,
            })
            .sum();
        match pending.take() {
            Some((ind, mut acc, d)) => {
                acc.push(' ');
                acc.push_str(l.trim());
                let d = d + depth;
                if d > 0 { pending = Some((ind, acc, d)) } else { lines.push((ind, acc)) }
            }
            None => {
                let ind = l.len() - l.trim_start().len();
                if depth > 0 { pending = Some((ind, l.trim().to_string(), depth)) } else { lines.push((ind, l.trim().to_string())) }
            }
        }
    }
    if pending.is_some() {
        return Err("an unclosed `[` or `{`".into());
    }
    let mut pos = 0;
    let node = block_map(&lines, &mut pos, 0)?;
    if pos < lines.len() {
        return Err(format!("unexpected indentation at `{}`", lines[pos].1));
    }
    Ok(node)
}

fn block_map(lines: &[(usize, String)], pos: &mut usize, indent: usize) -> Result<Node, String> {
    let mut m = Vec::new();
    while *pos < lines.len() && lines[*pos].0 == indent {
        let line = &lines[*pos].1;
        let Some(colon) = line.find(": ").or_else(|| line.ends_with(':').then(|| line.len() - 1)) else {
            return Err(format!("expected `key: value`, found `{line}`"));
        };
        let key = line[..colon].trim().trim_matches('"').trim_matches('\'').to_string();
        let rest = line[colon + 1..].trim();
        *pos += 1;
        let value = if rest.is_empty() {
            match lines.get(*pos) {
                Some(&(ind, _)) if ind > indent => block_map(lines, pos, ind)?,
                _ => Node::Scalar(String::new()),
            }
        } else {
            parse_flow(rest).map_err(|e| format!("`{key}`: {e}"))?
        };
        m.push((key, value));
    }
    Ok(Node::Map(m))
}

/// A camera's calibration: intrinsics and distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    pub intrinsics: Intrinsics,
    pub distortion: Distortion,
}

fn matrix(root: &Node, key: &str, rows: usize, cols: usize) -> Result<Vec<f64>, String> {
    let node = root.get(key).ok_or_else(|| format!("no `{key}`"))?;
    let data = match node {
        Node::Seq(_) => node.numbers(),
        _ => node.get("data").and_then(Node::numbers),
    }
    .ok_or_else(|| format!("`{key}` has no list of numbers `data`"))?;
    for (field, want) in [("rows", rows), ("cols", cols)] {
        if let Some(n) = node.get(field).and_then(Node::number)
            && want > 0
            && n != want as f64
        {
            return Err(format!("`{key}.{field}` is {n}, expected {want}"));
        }
    }
    if rows * cols > 0 && data.len() != rows * cols {
        return Err(format!("`{key}` has {} numbers, expected {}", data.len(), rows * cols));
    }
    Ok(data)
}

impl Calibration {
    /// Reads a ROS camera_info YAML or an OpenCV FileStorage YAML, telling
    /// them apart by their keys (`camera_matrix` + `distortion_coefficients`
    /// in both; ROS's `distortion_model` must be `plumb_bob` or
    /// `rational_polynomial` with zero rational terms).
    pub fn from_yaml(text: &str) -> Result<Self, String> {
        let root = parse_yaml(text)?;
        let num = |k: &str| root.get(k).and_then(Node::number).ok_or_else(|| format!("no number `{k}`"));
        let (width, height) = (num("image_width")?, num("image_height")?);
        if !(width >= 1.0
            && height >= 1.0
            && width.fract() == 0.0
            && height.fract() == 0.0
            && width <= u32::MAX as f64
            && height <= u32::MAX as f64)
        {
            return Err(format!("image size {width} x {height} is not a positive whole number of pixels"));
        }
        let k = matrix(&root, "camera_matrix", 3, 3)?;
        if k[1] != 0.0 {
            return Err(format!("camera_matrix has a skew of {}: not supported", k[1]));
        }
        if let Some(Node::Scalar(model)) = root.get("distortion_model")
            && !matches!(model.as_str(), "plumb_bob" | "rational_polynomial")
        {
            return Err(format!("distortion_model `{model}`: only plumb_bob (k1, k2, p1, p2, k3) is supported"));
        }
        let d = matrix(&root, "distortion_coefficients", 0, 0).or_else(|_| matrix(&root, "dist_coeffs", 0, 0))?;
        let intrinsics = Intrinsics { width: width as u32, height: height as u32, px: k[0], py: k[4], u0: k[2], v0: k[5] };
        intrinsics.validate().map_err(|e| e.to_string())?;
        Ok(Self { intrinsics, distortion: Distortion::from_opencv(&d)? })
    }

    /// Reads a calibration file (either YAML of the module doc).
    pub fn from_file(path: &Path) -> Result<Self, CameraError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CameraError::Io { path: shown.clone(), source })?;
        Self::from_yaml(&text).map_err(|message| CameraError::Parse { path: shown, message })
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

    const ROS: &str = "image_width: 656
image_height: 494
camera_name: jai_cm030
camera_matrix:
  rows: 3
  cols: 3
  data: [1081.5, 0, 327.2, 0, 1080.9, 246.8, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.12, 0.08, 0.001, -0.0005, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [1081.5, 0, 327.2, 0, 0, 1080.9, 246.8, 0, 0, 0, 1, 0]
";

    const OPENCV: &str = "%YAML:1.0
---
calibration_time: \"Tue 01 Jan 2030\"
image_width: 656
image_height: 494
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1.0815e+03, 0., 3.272e+02, 0., 1.0809e+03,
       2.468e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ -1.2e-01, 8.0e-02, 1.0e-03, -5.0e-04, 0. ]
avg_reprojection_error: 0.21 # pixels
";

    #[test]
    fn reads_ros_and_opencv_alike() {
        let a = Calibration::from_yaml(ROS).unwrap();
        let b = Calibration::from_yaml(OPENCV).unwrap();
        assert_eq!(a, b);
        assert_eq!((a.intrinsics.width, a.intrinsics.height), (656, 494));
        assert_eq!((a.intrinsics.px, a.intrinsics.v0), (1081.5, 246.8));
        assert_eq!(a.distortion.to_opencv(), [-0.12, 0.08, 0.001, -0.0005, 0.0]);
    }

    #[test]
    fn camera_info_round_trips() {
        let a = Calibration::from_yaml(ROS).unwrap();
        let text = a.to_camera_info_yaml("sim");
        assert_eq!(Calibration::from_yaml(&text).unwrap(), a);
        assert!(text.contains("distortion_model: plumb_bob"));
    }

    #[test]
    fn bad_files_say_why() {
        assert!(Calibration::from_yaml("image_width: 656\n").unwrap_err().contains("image_height"));
        let e = Calibration::from_yaml(&ROS.replace("plumb_bob", "equidistant")).unwrap_err();
        assert!(e.contains("equidistant"), "{e}");
        let e = Calibration::from_yaml(&ROS.replace("[1081.5, 0, 327.2, 0, 1080.9, 246.8, 0, 0, 1]", "[1, 2, 3]")).unwrap_err();
        assert!(e.contains("camera_matrix"), "{e}");
        assert!(Calibration::from_yaml("camera_matrix: [1, 2").is_err());
    }
}
