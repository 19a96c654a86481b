"""Interaction rows against numpy finite differences of the features under
a camera twist v_c = (v, w) (camera frame): the target's points move in the
camera frame as dP/dt = -v - w x P, project to x = X/Z, y = Y/Z, and the
moments of the projected outline change by L v_c. The plane of the rows is
the target's own, 1/Z = A x + B y + C with (A, B, C) = n / d for the plane
n . P = d."""

import numpy as np
import pytest

import moment_servo as ms

H = 1e-6


def outline_m(name):
    """The target's outline in its own frame, metres (its image at the
    identity pose, 1 m away, in normalized coordinates is the outline)."""
    return ms.project(name, ms.pose([0.0, 0.0, 1.0]), camera=ms.Camera(20000, 20000, px=1000.0, py=1000.0))


def setup(name, c_T_o):
    pts = outline_m(name)
    R, t = c_T_o[:3, :3], c_T_o[:3, 3]
    P = (R @ np.c_[pts, np.zeros(len(pts))].T).T + t
    n = R[:, 2]
    d = n @ t
    if d < 0:
        n, d = -n, -d
    return P, tuple(n / d)


def moved(P, twist, h):
    v, w = np.asarray(twist[:3]), np.asarray(twist[3:])
    return P - h * (v + np.cross(w, P))


def region(P):
    return ms.Region.from_polygon(P[:, :2] / P[:, 2:3], order=7)


def fd(P, f):
    """The row of f by central differences, one unit twist at a time."""
    row = np.zeros(6)
    for k in range(6):
        e = np.eye(6)[k]
        row[k] = (f(region(moved(P, e, H))) - f(region(moved(P, e, -H)))) / (2 * H)
    return row


POSES = {
    "whale": ms.pose([0.012, -0.008, 0.14], [14.0, -21.0, 33.0]),
    "star": ms.pose([-0.01, 0.006, 0.12], [-18.0, 9.0, 70.0]),
}


@pytest.mark.parametrize("name", sorted(POSES))
def test_rows_of_xg_yg_a_alpha_and_the_invariants(name):
    P, plane = setup(name, POSES[name])
    r = region(P)
    rows = r.interaction(plane)
    for key, f in [("xg", lambda g: g.xg), ("yg", lambda g: g.yg), ("a", lambda g: g.area), ("alpha", lambda g: g.alpha)]:
        want = fd(P, f)
        assert np.abs(rows[key] - want).max() <= 1e-6 * np.abs(want).max(), key
    c = r.c
    for k in range(10):
        if not np.isfinite(c[k]) or abs(c[k]) > 1e6:
            continue  # 0/0 for the centrally symmetric star's odd invariants
        want = fd(P, lambda g: g.c[k])
        assert np.abs(rows["c"][k] - want).max() <= 1e-5 * max(np.abs(want).max(), 1e-3 * abs(c[k])), f"c{k + 1}"


def test_rows_of_raw_and_central_moments():
    P, plane = setup("whale", POSES["whale"])
    r = region(P)
    for i, j in [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (2, 1), (1, 3), (3, 2)]:
        want = fd(P, lambda g: g.m[i, j])
        assert np.abs(r.l_m(i, j, plane) - want).max() <= 1e-6 * np.abs(want).max(), ("m", i, j)
        if i + j >= 2:
            want = fd(P, lambda g: g.mu[i, j])
            assert np.abs(r.l_mu(i, j, plane) - want).max() <= 1e-6 * np.abs(want).max(), ("mu", i, j)


def zyx(R):
    """(beta, gamma) of R = Rz(alpha) Ry(gamma) Rx(beta)."""
    return np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(R[2, 0])


def rotation(w):
    """exp([w]x) by Rodrigues' formula."""
    th = np.linalg.norm(w)
    if th == 0:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def test_the_papers_interaction_matrix():
    """J's rows: x_g, y_g, a, alpha as above, and the tilt rows m_x = beta,
    m_y = gamma of cd_R_c = c_R_o^T, which turns as cd_R_c exp([w]x h)."""
    c_T_o = POSES["whale"]
    P, plane = setup("whale", c_T_o)
    r = region(P)
    cd_R_c = c_T_o[:3, :3].T
    beta, gamma = zyx(cd_R_c)
    J = ms.interaction_matrix(r, plane, beta, gamma)
    rows = r.interaction(plane)
    for k, key in [(0, "xg"), (1, "yg"), (2, "a"), (5, "alpha")]:
        assert np.array_equal(J[k], rows[key])
    for k in range(6):
        e = np.eye(6)[k]
        bp, gp = zyx(cd_R_c @ rotation(e[3:] * H))
        bm, gm = zyx(cd_R_c @ rotation(-e[3:] * H))
        assert J[3, k] == pytest.approx((bp - bm) / (2 * H), abs=1e-8)
        assert J[4, k] == pytest.approx((gp - gm) / (2 * H), abs=1e-8)
    s = ms.features(r, beta, gamma)
    assert s.tolist() == [r.xg, r.yg, r.area, beta, gamma, r.alpha]
