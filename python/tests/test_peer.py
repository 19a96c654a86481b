"""Moments against an independent peer: the Machine Vision Toolbox for
Python (machinevision-toolbox-python, `Image.mpq`, `upq`, `npq`).

Conventions. The toolbox sums point samples at the pixel centres in pixel
coordinates, m_pq = Σ I(u, v) u^p v^q, with u the column and v the row from
0. moment-servo integrates each pixel's square [u - 1/2, u + 1/2] x
[v - 1/2, v + 1/2] exactly, in normalized coordinates; with the camera
px = py = 1, u0 = v0 = 0 its coordinates are the toolbox's pixel
coordinates. The two agree exactly on m00, m10 and m01; from the second
order on, the square's integral adds the even terms of the binomial
expansion about the centre:

    ∫ x^i dx over [u - 1/2, u + 1/2] = Σ_(k even <= i) C(i, k) u^(i-k) 2^-k / (k + 1)

so m20 and mu20 (and m02, mu02) differ by exactly m00 / 12 pixel^2, a
relative difference of m00 / (12 mu20): 1e-4 to 1e-3 for the targets
here. With that correction the two agree to rounding at every order tested
(up to 5). Grey images: the
toolbox weights by the value, moment-servo by value / 255, so the toolbox
is given the image / 255.
"""

from math import comb

import numpy as np
import pytest

import moment_servo as ms

mvt = pytest.importorskip("machinevisiontoolbox")

PIXELS = ms.Camera(656, 494, px=1.0, py=1.0, u0=0.0, v0=0.0)
ORDER = 5


def square_correction(point):
    """moment-servo's exact square integrals from the toolbox's point sums:
    m_ij = Σ_(k, l even) C(i,k) C(j,l) 2^-(k+l) / ((k+1)(l+1)) m'_(i-k, j-l)."""
    out = {}
    for i in range(ORDER + 1):
        for j in range(ORDER + 1 - i):
            s = 0.0
            for k in range(0, i + 1, 2):
                for l in range(0, j + 1, 2):
                    s += comb(i, k) * comb(j, l) * 0.5 ** (k + l) / ((k + 1) * (l + 1)) * point[(i - k, j - l)]
            out[(i, j)] = s
    return out


def images():
    """The star and whale rendered binary (1 sample per pixel) and grey (4 x 4)."""
    views = {
        "star": ms.pose([0.01, -0.004, 0.12], [15.0, -20.0, 30.0]),
        "whale": ms.pose([-0.008, 0.006, 0.11], [-10.0, 12.0, -50.0]),
    }
    for name, c_T_o in views.items():
        yield name, "binary", ms.render(name, c_T_o, supersample=1)
        yield name, "grey", ms.render(name, c_T_o, supersample=4)


@pytest.mark.parametrize("name,density,img", list(images()), ids=lambda x: x if isinstance(x, str) else "")
def test_raw_central_and_normalized_moments_agree_with_the_toolbox(name, density, img):
    weights = (img > 127).astype(float) if density == "binary" else img.astype(float) / 255.0
    peer = mvt.Image(weights, dtype=np.float64)  # (the default keeps float images in float32)
    ours = ms.Region.from_image(img, camera=PIXELS, density=density, order=ORDER)
    m, mu = ours.m, ours.mu
    pm = {(i, j): peer.mpq(i, j) for i in range(ORDER + 1) for j in range(ORDER + 1 - i)}
    pu = {(i, j): peer.upq(i, j) for i in range(ORDER + 1) for j in range(ORDER + 1 - i)}
    # Zeroth and first order: the same sums.
    for ij in [(0, 0), (1, 0), (0, 1)]:
        assert m[ij] == pytest.approx(pm[ij], rel=1e-12)
    # Second order: the square adds exactly m00 / 12 to m20, mu20, m02, mu02.
    assert m[2, 0] - pm[(2, 0)] == pytest.approx(m[0, 0] / 12, rel=1e-6)
    assert mu[0, 2] - pu[(0, 2)] == pytest.approx(m[0, 0] / 12, rel=1e-6)
    assert m[1, 1] == pytest.approx(pm[(1, 1)], rel=1e-12)
    # Corrected, every moment to order 5 agrees to rounding: relative to the
    # largest terms of the sums, m00 R^(i+j), R the farthest pixel coordinate
    # (raw) or the centroid's distance plus the region's size (central, which
    # moment-servo expands from the raw moments).
    cm, cu = square_correction(pm), square_correction(pu)
    big = max(img.shape)
    size = np.sqrt((mu[2, 0] + mu[0, 2]) / mu[0, 0])
    reach = abs(ours.xg) + abs(ours.yg) + 3 * size
    for (i, j), v in cm.items():
        assert abs(m[i, j] - v) <= 1e-13 * m[0, 0] * big ** (i + j), (i, j)
    for (i, j), v in cu.items():
        assert abs(mu[i, j] - v) <= 1e-13 * m[0, 0] * reach ** (i + j), (i, j)
    # npq = upq / m00^((p+q)/2 + 1): moment-servo's, from its mu_pq, is the
    # toolbox's plus the pixel square's term.
    for (i, j) in [(2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3), (4, 0), (2, 2)]:
        g = (i + j) / 2 + 1
        ours_n = mu[i, j] / m[0, 0] ** g
        peer_n = peer.npq(i, j) + (cu[(i, j)] - pu[(i, j)]) / m[0, 0] ** g
        assert abs(ours_n - peer_n) <= 1e-13 * reach ** (i + j) / m[0, 0] ** (g - 1), (i, j)


def test_the_uncorrected_difference_is_the_pixel_square():
    """Its size, for the record: the relative difference of mu20 is
    m00 / (12 mu20), 1e-3 and below for these targets."""
    img = ms.render("whale", ms.pose([0.0, 0.0, 0.1], [0.0, 0.0, 20.0]), supersample=1)
    peer = mvt.Image((img > 127).astype(float), dtype=np.float64)
    ours = ms.Region.from_image(img, camera=PIXELS, order=2)
    rel = (ours.mu[2, 0] - peer.upq(2, 0)) / peer.upq(2, 0)
    assert rel == pytest.approx(ours.m[0, 0] / 12 / peer.upq(2, 0), rel=1e-6)
    assert 0 < rel < 1e-3
