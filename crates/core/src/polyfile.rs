//! Plain-text polygon files: one vertex `x y` per line (whitespace or a comma
//! between), not closed, either orientation; blank lines and `#` comments are
//! skipped. Used for polygons in normalized image coordinates (`inspect`) and
//! for target outlines in metres (`target`).

use std::path::Path;
use thiserror::Error;

/// Errors of polygon files; each names the file and, where it applies, the line.
#[derive(Debug, Error)]
pub enum PolyFileError {
    #[error("cannot read polygon file {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}:{line}: expected two numbers `x y`, got `{text}`")]
    Fields { path: String, line: usize, text: String },
    #[error("{path}:{line}: `{text}` is not a number")]
    NotANumber { path: String, line: usize, text: String },
    #[error("{path}:{line}: `{text}` is not a finite number")]
    NotFinite { path: String, line: usize, text: String },
}

/// Parses polygon text; `path` only names the source in errors.
pub fn parse_xy(text: &str, path: &str) -> Result<Vec<[f64; 2]>, PolyFileError> {
    let mut out = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let fields: Vec<&str> = body.split(|c: char| c.is_whitespace() || c == ',').filter(|f| !f.is_empty()).collect();
        if fields.len() != 2 {
            return Err(PolyFileError::Fields { path: path.into(), line, text: body.into() });
        }
        let mut xy = [0.0; 2];
        for (k, f) in fields.iter().enumerate() {
            let v: f64 = f.parse().map_err(|_| PolyFileError::NotANumber { path: path.into(), line, text: (*f).into() })?;
            if !v.is_finite() {
                return Err(PolyFileError::NotFinite { path: path.into(), line, text: (*f).into() });
            }
            xy[k] = v;
        }
        out.push(xy);
    }
    Ok(out)
}

/// Reads a polygon file.
pub fn read_xy(path: &Path) -> Result<Vec<[f64; 2]>, PolyFileError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| PolyFileError::Io { path: shown.clone(), source })?;
    parse_xy(&text, &shown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_comments_commas_and_blank_lines() {
        let v = parse_xy("# a triangle\n0 0\n\n1.5, 0 # right\n0 1e-1\n", "t").unwrap();
        assert_eq!(v, vec![[0.0, 0.0], [1.5, 0.0], [0.0, 0.1]]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_xy("0 0\n1 x\n", "f.poly").unwrap_err().to_string();
        assert_eq!(e, "f.poly:2: `x` is not a number");
        let e = parse_xy("0 0\n1 NaN\n", "f.poly").unwrap_err().to_string();
        assert_eq!(e, "f.poly:2: `NaN` is not a finite number");
        let e = parse_xy("0 0 3\n", "f.poly").unwrap_err().to_string();
        assert!(e.starts_with("f.poly:1: expected two numbers"));
    }
}
