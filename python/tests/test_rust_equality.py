"""The Python package gives the Rust crates' numbers bit for bit, on the
inputs of tests/data/rust_values.json (which tests/fixture.rs checks
against the crates on every `cargo test`)."""

import hashlib

import numpy as np

import moment_servo as ms


def as_json(a):
    """An array as the fixture's lists, NaN as None (JSON null)."""
    return [None if np.isnan(v) else float(v) for v in np.ravel(a)]


def test_polygon_report_is_inspects(rust_values):
    p = rust_values["polygon"]
    v = np.array(p["vertices"])
    assert ms.project("whale", np.array(p["c_T_o"])).tolist() == p["vertices"]
    r = ms.Region.from_polygon(v)
    assert r.report(p["plane"]) == p["report"]
    m = ms.moments_polygon(v, 6)
    mu = r.mu
    for i, row in enumerate(p["report"]["m"]):
        for j, value in enumerate(row):
            assert m[i, j] == value
            assert r.m[i, j] == value
            assert mu[i, j] == p["report"]["mu"][i][j]
    assert as_json(r.invariants) == p["report"]["I"]
    assert as_json(r.c) == p["report"]["c"]
    assert (r.xg, r.yg, r.area, r.alpha) == (p["report"]["xg"], p["report"]["yg"], p["report"]["a"], p["report"]["alpha"])
    rows = r.interaction(p["plane"])
    for key in ("xg", "yg", "a", "alpha"):
        assert rows[key].tolist() == p["report"]["L"][key]
    assert rows["c"].tolist() == p["report"]["L"]["c"]


def test_features_and_interaction_matrices(rust_values):
    p = rust_values["polygon"]
    r = ms.Region.from_polygon(np.array(p["vertices"]))
    assert ms.features(r, p["beta"], p["gamma"]).tolist() == p["features"]
    assert ms.interaction_matrix(r, p["plane"], p["beta"], p["gamma"]).tolist() == p["interaction"]
    t = p["tahri"]
    pair = tuple(t["pair"])
    assert ms.tahri_features(r, pair, t["a_star"], t["z_star"]).tolist() == t["features"]
    assert ms.tahri_interaction(r, p["plane"], pair, t["a_star"], t["z_star"]).tolist() == t["interaction"]


def test_render_and_image_moments(rust_values):
    p = rust_values["image"]
    img = ms.render(p["target"], np.array(p["c_T_o"]), supersample=p["supersample"], renderer="cpu")
    assert img.dtype == np.uint8 and img.shape == (494, 656)
    assert hashlib.sha256(img.tobytes()).hexdigest() == p["sha256"]
    assert ms.Region.from_image(img, density="grey").report() == p["grey"]
    assert ms.Region.from_image(img, threshold=127).report() == p["binary"]
    est = ms.TiltEstimator.load("whale")
    assert list(est.estimate_image(img)) == p["estimate_whale_grey"]


def test_tilt_estimates(rust_values):
    for name, e in rust_values["estimate"].items():
        est = ms.TiltEstimator.load(name)
        assert est.moment_order == e["order"]
        m = ms.moments_exact(name, np.array(e["c_T_o"]), order=e["order"])
        beta, gamma = est.estimate(ms.Region.from_moments(m))
        assert (beta, gamma) == (e["beta"], e["gamma"]), name


def test_task1_run_is_the_crates(rust_values):
    e = rust_values["run"]
    log, summary = ms.run(e["scene"], e["method"], renderer=e["renderer"])
    assert summary == e["summary"]
    assert list(log) == e["columns"]
    n = len(log["t_s"])
    assert n == e["rows"]
    for k, name in enumerate(e["columns"]):
        col = log[name]
        assert len(col) == n
        for row, at in ((e["first_row"], 0), (e["last_row"], n - 1)):
            want = row[k]
            assert (np.isnan(col[at]) and want is None) or col[at] == want, name
