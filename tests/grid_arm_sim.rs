//! `grid --backend hardware` against the simulated cell: Task 1's star
//! taught at the desired view (`teach` over `serve-sim --start desired`),
//! then its grid taken on the arm over +-10 deg at 5 deg. The simulated
//! e-stop opens mid-grid: the grid stops with the nodes taken kept in its
//! journal; on a fresh cell the same command resumes and finishes. Row by
//! row, the grid is compared with the rendered grid of the star (exact
//! moments): the tilt by the measured joints within 0.05 deg of the node,
//! each invariant c1..c10 within 2 % of its range over the grid.
#![cfg(feature = "hardware")]

mod support;

use moment_servo_workbench::grid::Grid;
use std::path::Path;
use std::process::Command;
use support::serve;

fn cli(root: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_moment-servo")).current_dir(root).args(args).output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    support::assert_user_text(args[0], &said);
    (out.status.code().unwrap_or(-1), said)
}

#[test]
fn the_grid_on_the_arm_resumes_after_an_e_stop_and_matches_the_rendered_grid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let tmp = support::scratch("grid-arm");
    let s = |p: &Path| p.display().to_string();
    let (info, cell, csv, sim) = (tmp.join("camera_info.yaml"), tmp.join("cell"), tmp.join("grid.csv"), tmp.join("sim.csv"));
    let served = serve(
        root,
        &["task1", "--start", "desired", "--ideal-camera", "--duration-s", "600", "--camera-info", &s(&info), "--estop-after-s", "6"],
    );
    let (code, said) = cli(
        root,
        &["teach", "--camera", &served.camera, "--calib", &s(&info), "--depth-m", "0.1", "--no-learn", "--arm", &served.arm]
            .iter()
            .copied()
            .chain(["--robot", "puma260", "--out", &s(&cell)])
            .collect::<Vec<_>>(),
    );
    assert_eq!(code, 0, "{said}");
    let grid = |arm: &str, camera: &str| {
        cli(
            root,
            &[
                "grid",
                "--backend",
                "hardware",
                "--taught",
                &s(&cell),
                "--robot",
                "puma260",
                "--arm",
                arm,
                "--camera",
                camera,
                "--range-deg",
                "10",
                "--step-deg",
                "5",
                "--speed-fraction",
                "0.2",
                "--settle-s",
                "0.1",
                "--out",
                &s(&csv),
            ],
        )
    };
    // Stopped by the e-stop: the journal keeps what was taken.
    let (code, said) = grid(&served.arm, &served.camera);
    println!("{said}");
    assert_eq!(code, 2, "{said}");
    assert!(said.contains("grid stopped at node") && said.contains("rerun the same command to resume"), "{said}");
    assert!(said.contains("fault (e-stop)"), "{said}");
    assert!(!csv.exists(), "no grid CSV from a grid cut short");
    let journal = std::fs::read_to_string(tmp.join("grid.nodes.csv")).unwrap();
    let kept = journal.lines().filter(|l| !l.starts_with('#')).count() - 1;
    assert!(kept > 0 && kept < 25, "{kept} nodes kept:\n{journal}");
    drop(served);
    // Resumed on a fresh cell at the taught view.
    let served = serve(root, &["task1", "--start", "desired", "--ideal-camera", "--duration-s", "600"]);
    let (code, said) = grid(&served.arm, &served.camera);
    println!("{said}");
    assert_eq!(code, 0, "{said}");
    assert!(said.contains(&format!("resuming {}: {kept} of 25 nodes taken", tmp.join("grid.nodes.csv").display())), "{said}");
    drop(served);
    let (arm, _) = Grid::read(&csv).unwrap();
    assert_eq!(arm.rows.len(), 25);
    assert_eq!(arm.spec.renderer, "arm");
    let (code, said) = cli(root, &["grid", "--target", "star", "--range-deg", "10", "--step-deg", "5", "--out", &s(&sim)]);
    assert_eq!(code, 0, "{said}");
    let (rendered, _) = Grid::read(&sim).unwrap();
    // Each invariant's range over the paper's +-40 deg, the scale of its differences.
    let wide = tmp.join("wide.csv");
    let (code, said) = cli(root, &["grid", "--target", "star", "--range-deg", "40", "--step-deg", "5", "--out", &s(&wide)]);
    assert_eq!(code, 0, "{said}");
    let (wide, _) = Grid::read(&wide).unwrap();
    // The journal's tilt by the joints, per node.
    let journal = std::fs::read_to_string(tmp.join("grid.nodes.csv")).unwrap();
    let mut lines = journal.lines().filter(|l| !l.starts_with('#'));
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (bj, gj) = (at("beta_joints_deg"), at("gamma_joints_deg"));
    let nodes: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(nodes.len(), 25);
    let inv: Vec<usize> = (1..=10).map(|k| arm.column_index(&format!("c{k}")).unwrap()).collect();
    let range: Vec<f64> = inv
        .iter()
        .map(|&c| {
            let v = wide.rows.iter().map(|r| r[c]);
            v.clone().fold(f64::MIN, f64::max) - v.fold(f64::MAX, f64::min)
        })
        .collect();
    println!("beta | max |d beta| | max |d gamma| | max |d c_k| / range(c_k) over +-40 deg, k = 1..10");
    for beta in [-10.0, -5.0, 0.0, 5.0, 10.0] {
        let rows: Vec<usize> = (0..25).filter(|&i| arm.rows[i][0] == beta).collect();
        let node = |i: usize| nodes.iter().find(|n| n[0] == arm.rows[i][0] && n[1] == arm.rows[i][1]).unwrap();
        let db = rows.iter().map(|&i| (node(i)[bj] - arm.rows[i][0]).abs()).fold(0.0, f64::max);
        let dg = rows.iter().map(|&i| (node(i)[gj] - arm.rows[i][1]).abs()).fold(0.0, f64::max);
        let dc: Vec<f64> = (0..10)
            .map(|k| rows.iter().map(|&i| (arm.rows[i][inv[k]] - rendered.rows[i][inv[k]]).abs() / range[k]).fold(0.0, f64::max))
            .collect();
        println!("{beta:+5.1} | {db:.4} | {dg:.4} | {}", dc.iter().map(|d| format!("{:.4}", d)).collect::<Vec<_>>().join(" "));
        assert!(db < 0.05 && dg < 0.05, "beta {beta}: {db} {dg}");
        // The star's five-fold symmetry makes the second-order anisotropy
        // vanish at the flat view: there c2..c6, c9 and c10 are ratios of
        // vanishing moments, and a pixel's difference moves them anywhere.
        for &i in &rows {
            let near_flat = arm.rows[i][0].abs().max(arm.rows[i][1].abs()) <= 5.0;
            for k in 0..10 {
                let d = (arm.rows[i][inv[k]] - rendered.rows[i][inv[k]]).abs() / range[k];
                if near_flat && ![0, 6, 7].contains(&k) {
                    continue;
                }
                assert!(d < 0.02, "node ({}, {}): c{} differs by {d} of its range", arm.rows[i][0], arm.rows[i][1], k + 1);
            }
        }
    }
    let frames = std::fs::read_dir(tmp.join("grid.frames")).unwrap().count();
    assert!(frames >= 25, "{frames} frames");
    let _ = std::fs::remove_dir_all(&tmp);
}
