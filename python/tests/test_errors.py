"""Bad input raises the right exception with the command line's message,
and never a Rust panic (pyo3's PanicException derives from BaseException,
so pytest.raises(ValueError) would not catch one)."""

import numpy as np
import pytest

import moment_servo as ms

TRI = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])


@pytest.mark.parametrize(
    "vertices,message",
    [
        (np.zeros((5, 3)), r"\(N, 2\) array, got shape \(5, 3\)"),
        (np.zeros(4), r"\(N, 2\) array, got shape \(4,\)"),
        (np.empty((0, 2)), "at least 3 vertices, got 0"),
        ([], "at least 3 vertices, got 0"),
        ([[0.0, 0.0], [0.1, 0.0]], "at least 3 vertices, got 2"),
        ([[0.0, 0.0], [0.1, np.nan], [0.0, 0.1]], "vertex 1 is not finite"),
        ([[0.0, 0.0], [0.1, np.inf], [0.0, 0.1]], "vertex 1 is not finite"),
        ([[0.0, 0.0], [0.1, 0.1], [0.2, 0.2]], "zero area"),
        ("abc", "must be an array of numbers"),
    ],
)
def test_bad_polygons(vertices, message):
    with pytest.raises(ValueError, match=message):
        ms.moments_polygon(vertices, 3)
    with pytest.raises(ValueError, match=message):
        ms.Region.from_polygon(vertices)


def test_bad_orders_and_moments():
    with pytest.raises(ValueError, match="at most 32"):
        ms.moments_polygon(TRI, 33)
    with pytest.raises(ValueError, match="square"):
        ms.Region.from_moments(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="zero area"):
        ms.Region.from_moments(np.zeros((3, 3)))
    m = ms.moments_polygon(TRI, 3)
    m[1, 1] = np.nan
    with pytest.raises(ValueError, match=r"m\[1\]\[1\] is not finite"):
        ms.Region.from_moments(m)
    r = ms.Region.from_polygon(TRI, order=3)
    with pytest.raises(ValueError, match="order 5 are needed, only order 3"):
        r.invariants
    with pytest.raises(ValueError, match="order 6 are needed"):
        r.interaction()
    with pytest.raises(ValueError, match="order 4 are needed"):
        r.l_m(2, 1)
    with pytest.raises(ValueError, match="finite"):
        ms.Region.from_polygon(TRI).interaction((0.0, np.nan, 1.0))
    with pytest.raises(ValueError, match="order 2 are needed"):
        ms.Region.from_polygon(TRI, order=1).alpha
    with pytest.raises(ValueError, match="two of 1..10"):
        ms.tahri_features(ms.Region.from_polygon(TRI), (0, 11), 1e-3, 0.1)


def test_ill_defined_alpha():
    square = [[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]]
    r = ms.Region.from_polygon(square)
    with pytest.raises(ValueError, match="alpha is ill-defined"):
        r.alpha
    assert r.interaction()["alpha"] is None
    with pytest.raises(ValueError, match="alpha is ill-defined"):
        ms.features(r, 0.0, 0.0)


def test_bad_images_and_cameras():
    with pytest.raises(ValueError, match="no object pixel"):
        ms.moments_image(np.zeros((10, 12), np.uint8))
    with pytest.raises(ValueError, match="2-D"):
        ms.moments_image(np.zeros((3, 4, 5), np.uint8))
    with pytest.raises(ValueError, match="dtype float64"):
        ms.moments_image(np.zeros((10, 12)))
    with pytest.raises(ValueError, match="empty"):
        ms.moments_image(np.zeros((0, 12), np.uint8))
    with pytest.raises(ValueError, match="image is 12 x 10 but camera is 656 x 494"):
        ms.moments_image(np.full((10, 12), 255, np.uint8), camera=ms.Camera())
    with pytest.raises(ValueError, match="`px` must be finite and > 0"):
        ms.Camera(px=float("nan"))
    with pytest.raises(ValueError, match="at least 1 x 1"):
        ms.Camera(0, 10)
    with pytest.raises(ValueError, match="density"):
        ms.moments_image(np.full((10, 12), 255, np.uint8), density="colour")
    with pytest.raises(FileNotFoundError, match="cannot read camera file"):
        ms.Camera.from_toml("no/such/camera.toml")


def test_bad_poses_and_renders():
    with pytest.raises(ValueError, match="4 x 4"):
        ms.render("star", np.eye(3))
    bad = ms.pose()
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="not a rotation"):
        ms.render("star", bad)
    bad = ms.pose()
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        ms.project("star", bad)
    with pytest.raises(ValueError, match="behind or too close"):
        ms.render("star", ms.pose([0.0, 0.0, -0.1]))
    with pytest.raises(ValueError, match="supersampling must be 1"):
        ms.render("star", ms.pose(), supersample=0)
    with pytest.raises(ValueError, match="renderer must be one of"):
        ms.render("star", ms.pose(), renderer="opengl")
    with pytest.raises(ValueError, match="unknown target"):
        ms.render("dolphin", ms.pose())
    with pytest.raises(FileNotFoundError, match="cannot read polygon file"):
        ms.render("no/such/target.poly", ms.pose())
    with pytest.raises(ValueError, match="finite"):
        ms.pose(rotation_deg=[np.nan, 0.0, 0.0])


def test_bad_networks_scenes_and_runs(tmp_path):
    with pytest.raises(FileNotFoundError, match="cannot read network"):
        ms.TiltEstimator.load("no/such/net.json")
    garbage = tmp_path / "net.json"
    garbage.write_text("{ not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        ms.TiltEstimator.load(garbage)
    est = ms.TiltEstimator.load("star")
    with pytest.raises(ValueError, match="order"):
        est.estimate(ms.Region.from_polygon(TRI, order=3))
    with pytest.raises(ValueError, match="reads 6 inputs, got 2"):
        est.network([0.0, 1.0])
    with pytest.raises(FileNotFoundError, match="cannot read scene"):
        ms.run("no/such/scene.toml")
    with pytest.raises(ValueError, match="method must be one of nn, "):
        ms.run("task1", method="pid")
    with pytest.raises(ValueError, match="trained for target `whale`, but scene"):
        ms.run("task1", net="whale", renderer="exact")
    with pytest.raises(ValueError, match="step"):
        ms.grid("star", step_deg=0.0)
    with pytest.raises(ValueError, match="unknown input `c11`"):
        ms.train(ms.grid("whale", range_deg=4.0, step_deg=2.0), inputs=["c11"])
    with pytest.raises(ValueError, match="methods is empty"):
        ms.sweep(methods=[], n=1, renderer="exact")
