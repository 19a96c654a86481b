"""The estimator, the renders, runs and sweeps from Python: values that
must hold whatever the numbers' last bits."""

import threading

import numpy as np
import pytest

import moment_servo as ms


def view(beta_deg, gamma_deg, alpha_deg, z=0.1):
    """c_T_o of the target centred at depth z with cd_R_c = c_R_o^T =
    Rz(alpha) Ry(gamma) Rx(beta)."""
    T = ms.pose([0.0, 0.0, z], [beta_deg, gamma_deg, alpha_deg])
    T[:3, :3] = T[:3, :3].T.copy()
    return T


@pytest.mark.parametrize("name,tol_deg", [("star", 0.05), ("whale", 0.2)])
def test_estimates_read_the_true_tilt(name, tol_deg):
    est = ms.TiltEstimator.load(name)
    assert est.target == name
    for b, g, a in [(10.0, -20.0, 0.0), (-25.0, 15.0, 35.0), (30.0, 30.0, -60.0)]:
        m = ms.moments_exact(name, view(b, g, a), order=est.moment_order)
        beta, gamma = est.estimate(ms.Region.from_moments(m))
        assert np.degrees([beta, gamma]) == pytest.approx([b, g], abs=tol_deg)


def test_a_network_that_carries_its_outline_needs_no_target_file(tmp_path):
    """A network file with its outline (as `moment-servo learn` writes it)
    loads under a target name nobody knows, and reads as the shipped one."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    net = json.loads((root / "scenes/nets/whale.json").read_text())
    rows = [line.split() for line in (root / "scenes/targets/whale.poly").read_text().splitlines()]
    net["outline"] = [[float(x), float(y)] for x, y in (r for r in rows if r and not r[0].startswith("#"))]
    net["provenance"]["target"] = "my_object"
    (tmp_path / "my_object.json").write_text(json.dumps(net))
    est = ms.TiltEstimator.load(tmp_path / "my_object.json")
    shipped = ms.TiltEstimator.load("whale")
    assert est.target == "my_object"
    for b, g, a in [(10.0, -20.0, 0.0), (-25.0, 15.0, 35.0)]:
        m = ms.moments_exact("whale", view(b, g, a), order=est.moment_order)
        assert est.estimate(ms.Region.from_moments(m)) == pytest.approx(shipped.estimate(ms.Region.from_moments(m)), abs=1e-9)


def test_estimate_from_a_rendered_image():
    est = ms.TiltEstimator.load("whale")
    img = ms.render("whale", view(-20.0, 25.0, 40.0), supersample=15)
    beta, gamma = est.estimate_image(img)
    assert np.degrees([beta, gamma]) == pytest.approx([-20.0, 25.0], abs=0.5)


def test_render_moments_approach_the_exact_ones():
    T = view(15.0, -10.0, 20.0)
    exact = ms.Region.from_moments(ms.moments_exact("star", T))
    img = ms.render("star", T, supersample=15)
    r = ms.Region.from_image(img, density="grey")
    assert r.area == pytest.approx(exact.area, rel=1e-3)
    assert r.alpha == pytest.approx(exact.alpha, abs=1e-3)
    binary = ms.render("star", T, supersample=1)
    assert set(np.unique(binary)) <= {0, 255}


def test_grid_train_save_and_load(tmp_path):
    g = ms.grid("whale", range_deg=10.0, step_deg=2.0)
    assert len(g) == 121 and g.data.shape == (121, len(g.columns))
    assert g.spec["target"] == "whale" and "c1" in g.columns
    assert np.array_equal(np.unique(g.column("beta_deg")), np.arange(-10.0, 11.0, 2.0))
    g.save(tmp_path / "grid.csv")
    again = ms.Grid.load(tmp_path / "grid.csv")
    assert again.to_csv() == g.to_csv()
    est = ms.train(tmp_path / "grid.csv", inputs="paper", hidden=4, max_epochs=20, table_step_deg=0)
    assert est.inputs == ["c1", "c2", "c3", "c4"] and est.target == "whale"
    est.save(tmp_path / "net.json")
    loaded = ms.TiltEstimator.load(tmp_path / "net.json")
    x = [0.1, 0.2, 0.3, 0.4]
    assert loaded.network(x) == est.network(x)
    # The same training from the Grid object gives the same network.
    assert ms.train(g, inputs=["c1", "c2", "c3", "c4"], hidden=4, max_epochs=20, table_step_deg=0).network(x) == est.network(x)


def test_run_and_sweep():
    log, summary = ms.run("task1", "nn", renderer="exact")
    assert summary["outcome"] == "converged" and summary["scene"] == "task1"
    n = summary["steps"] + 1
    assert all(len(v) == n for v in log.values())
    assert np.abs(log["e_1"][-1]) * 1081.08 < 0.05  # within the centroid tolerance, px
    assert log["t_s"][-1] == pytest.approx(summary["time_s"])
    out = ms.sweep("star", ["nn", "tahri2005"], n=3, seed=1, renderer="exact")
    runs = out["runs"]
    assert len(runs["index"]) == 6 and runs["method"][:2] == ["nn", "tahri2005"]
    assert [s["method"] for s in out["stats"]] == ["nn", "tahri2005"]
    assert out["spec"]["n"] == 3 and out["summary"].startswith("# Sweep: star x 3 poses")


def test_long_calls_release_the_gil():
    """A Python thread keeps counting while a sweep runs in the main thread:
    it can only if the sweep released the GIL."""
    count = [0]
    stop = threading.Event()

    def counter():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=counter)
    t.start()
    try:
        before = count[0]
        ms.sweep("star", ["nn"], n=4, renderer="exact")
        during = count[0] - before
    finally:
        stop.set()
        t.join()
    assert during > 1000
