//! `moment-servo inspect` end to end: JSON keys, and every kind of bad input
//! answered by one clear line on stderr and exit status 2, never a panic.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_moment-servo"))
}

fn tmp(name: &str, contents: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("moment-servo-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, contents).unwrap();
    p
}

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/examples/blob.poly")
}

/// Runs inspect with `args`; expects exit 2 and one stderr line containing every `needles`.
fn fails(args: &[&str], needles: &[&str]) {
    let out = bin().arg("inspect").args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "args {args:?}: status {:?}, stderr {err}", out.status);
    assert!(!err.contains("panicked"), "panic: {err}");
    // clap's argument errors add a "For more information, try '--help'." hint.
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty() && !l.starts_with("For more information")).collect();
    assert_eq!(lines.len(), 1, "one line expected, got: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr for {args:?} lacks `{n}`: {err}");
    }
}

#[test]
fn polygon_json_has_the_documented_keys() {
    let out = bin().args(["inspect", "--polygon"]).arg(example()).args(["--plane", "0.1,-0.2,10", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    for k in ["m", "mu", "xg", "yg", "a", "alpha", "I", "c", "L"] {
        assert!(keys.contains(&k), "missing key {k}");
    }
    assert_eq!(v["m"].as_array().unwrap().len(), 6);
    assert_eq!(v["m"][2].as_array().unwrap().len(), 4, "m[i] has the j with i + j <= 5");
    assert_eq!(v["I"].as_array().unwrap().len(), 15);
    assert_eq!(v["c"].as_array().unwrap().len(), 10);
    for k in ["xg", "yg", "a", "alpha"] {
        assert_eq!(v["L"][k].as_array().unwrap().len(), 6);
    }
    assert_eq!(v["L"]["c"].as_array().unwrap().len(), 10);
    assert!(v["a"].as_f64().unwrap() > 0.0);
}

#[test]
fn image_and_polygon_agree() {
    // The blob rasterized at 4x the default focal length against its polygon.
    let poly: Vec<(f64, f64)> = std::fs::read_to_string(example())
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let mut it = l.split_whitespace().map(|x| x.parse::<f64>().unwrap());
            (it.next().unwrap(), it.next().unwrap())
        })
        .collect();
    let (w, h, f) = (656u32, 494u32, 1081.081081081081);
    let (u0, v0) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let mut img = image::GrayImage::new(w, h);
    for v in 0..h {
        let y = (v as f64 - v0) / f;
        let mut xs: Vec<f64> = Vec::new();
        for k in 0..poly.len() {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            if (a.1 <= y) != (b.1 <= y) {
                xs.push(a.0 + (y - a.1) / (b.1 - a.1) * (b.0 - a.0));
            }
        }
        xs.sort_by(f64::total_cmp);
        for u in 0..w {
            let x = (u as f64 - u0) / f;
            let inside = xs.chunks(2).any(|p| x >= p[0] && x < p[1]);
            img.put_pixel(u, v, image::Luma([if inside { 255 } else { 0 }]));
        }
    }
    let png = tmp("blob.png", &[]);
    img.save(&png).unwrap();
    let run = |args: Vec<std::ffi::OsString>| -> serde_json::Value {
        let out = bin().arg("inspect").args(args).arg("--json").output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let a = run(vec!["--image".into(), png.into_os_string()]);
    let b = run(vec!["--polygon".into(), example().into_os_string()]);
    let rel = |k: &str| (a[k].as_f64().unwrap() - b[k].as_f64().unwrap()).abs();
    assert!(rel("a") / b["a"].as_f64().unwrap() < 5e-3, "area {} vs {}", a["a"], b["a"]);
    assert!(rel("xg") * f < 0.1 && rel("yg") * f < 0.1, "centroid");
    assert!(rel("alpha").to_degrees() < 0.2, "alpha {} vs {}", a["alpha"], b["alpha"]);
}

#[test]
fn bad_polygon_files_are_clear_errors() {
    let two = tmp("two.poly", b"0 0\n1 0\n");
    fails(&["--polygon", two.to_str().unwrap()], &["two.poly", "at least 3 vertices"]);
    let word = tmp("word.poly", b"0 0\n1 zero\n0 1\n");
    fails(&["--polygon", word.to_str().unwrap()], &["word.poly:2", "`zero` is not a number"]);
    let nan = tmp("nan.poly", b"0 0\n1 NaN\n0 1\n");
    fails(&["--polygon", nan.to_str().unwrap()], &["nan.poly:2", "not a finite number"]);
    let flat = tmp("flat.poly", b"0 0\n1 1\n2 2\n");
    fails(&["--polygon", flat.to_str().unwrap()], &["flat.poly", "zero area"]);
    let three = tmp("three.poly", b"0 0 0\n");
    fails(&["--polygon", three.to_str().unwrap()], &["three.poly:1", "expected two numbers"]);
    fails(&["--polygon", "/nonexistent/p.poly"], &["/nonexistent/p.poly"]);
}

#[test]
fn bad_images_are_clear_errors() {
    fails(&["--image", "/nonexistent/x.png"], &["/nonexistent/x.png"]);
    let junk = tmp("junk.png", b"this is not a png");
    fails(&["--image", junk.to_str().unwrap()], &["junk.png"]);
    let black = tmp("black.png", &[]);
    image::GrayImage::new(64, 48).save(&black).unwrap();
    fails(&["--image", black.to_str().unwrap()], &["black.png", "no object pixel"]);
    let cam = tmp("cam.toml", b"width = 64\nheight = 48\npx = 0\npy = 100\nu0 = 32\nv0 = 24\n");
    fails(&["--image", black.to_str().unwrap(), "--camera", cam.to_str().unwrap()], &["cam.toml", "px"]);
}

#[test]
fn bad_planes_are_clear_errors() {
    let p = example();
    let p = p.to_str().unwrap();
    fails(&["--polygon", p, "--plane", "1,2"], &["--plane", "three numbers"]);
    fails(&["--polygon", p, "--plane", "1,x,2"], &["--plane", "B = `x` is not a number"]);
    fails(&["--polygon", p, "--plane", "1,NaN,2"], &["--plane", "not finite"]);
}
