"""Type stubs of moment_servo._native, the Rust extension of moment-servo."""

from os import PathLike
from typing import Any, Literal, Sequence, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
F64Array = npt.NDArray[np.float64]
U8Array = npt.NDArray[np.uint8]
PathOrStr = Union[str, "PathLike[str]"]
#: A target: "star", "whale", a .poly file (metres), or an (N, 2) outline in metres.
TargetSpec = Union[str, "PathLike[str]", ArrayLike]
Plane = Sequence[float]
Density = Literal["binary", "grey", "gray"]
Renderer = Literal["cpu", "wgpu", "auto"]
MomentRenderer = Literal["exact", "cpu", "wgpu", "auto"]
Method = Literal["nn", "nn-tilt-depth", "nn-constant-depth", "tahri2005", "nn-true-depth", "true-angles"]

__version__: str

class Camera:
    """Pinhole intrinsics: x = (u - u0)/px, y = (v - v0)/py. Default: the JAI
    CM-030 GE (656 x 494) with an 8 mm lens, principal point at the centre."""

    def __init__(
        self,
        width: int = 656,
        height: int = 494,
        px: float | None = None,
        py: float | None = None,
        u0: float | None = None,
        v0: float | None = None,
    ) -> None: ...
    @staticmethod
    def from_toml(path: PathOrStr) -> Camera: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def px(self) -> float: ...
    @property
    def py(self) -> float: ...
    @property
    def u0(self) -> float: ...
    @property
    def v0(self) -> float: ...
    def normalize(self, uv: ArrayLike) -> F64Array:
        """(N, 2) pixel points (u, v) to normalized (x, y)."""

class Region:
    """Raw and central moments of one region, and what is read from them."""

    @staticmethod
    def from_polygon(vertices: ArrayLike, order: int = 6) -> Region: ...
    @staticmethod
    def from_image(
        image: ArrayLike,
        camera: Camera | None = None,
        threshold: int = 127,
        density: Density = "binary",
        order: int = 6,
    ) -> Region: ...
    @staticmethod
    def from_moments(m: ArrayLike) -> Region: ...
    @property
    def order(self) -> int: ...
    @property
    def m(self) -> F64Array:
        """m[i][j] = m_ij, (order + 1, order + 1), zero above the order."""
    @property
    def mu(self) -> F64Array:
        """mu[i][j] = mu_ij, (order + 1, order + 1), zero above the order."""
    @property
    def xg(self) -> float: ...
    @property
    def yg(self) -> float: ...
    @property
    def area(self) -> float: ...
    @property
    def eccentricity(self) -> float: ...
    @property
    def alpha(self) -> float:
        """Radians; ValueError where ill-defined."""
    @property
    def invariants(self) -> F64Array:
        """I_1..I_15, shape (15,)."""
    @property
    def c(self) -> F64Array:
        """c_1..c_10, shape (10,)."""
    def l_m(self, i: int, j: int, plane: Plane = (0.0, 0.0, 1.0)) -> F64Array: ...
    def l_mu(self, i: int, j: int, plane: Plane = (0.0, 0.0, 1.0)) -> F64Array: ...
    def interaction(self, plane: Plane = (0.0, 0.0, 1.0)) -> dict[str, F64Array | None]:
        """Rows of xg, yg, a, alpha (6,), I (15, 6), c (10, 6)."""
    def report(self, plane: Plane = (0.0, 0.0, 1.0)) -> dict[str, Any]:
        """The `moment-servo inspect --json` report."""

def moments_polygon(vertices: ArrayLike, order: int = 6) -> F64Array: ...
def moments_image(
    image: ArrayLike,
    camera: Camera | None = None,
    threshold: int = 127,
    density: Density = "binary",
    order: int = 6,
) -> F64Array: ...
def central_moments(m: ArrayLike) -> F64Array: ...
def project(target: TargetSpec, c_T_o: ArrayLike, camera: Camera | None = None) -> F64Array: ...
def moments_exact(target: TargetSpec, c_T_o: ArrayLike, camera: Camera | None = None, order: int = 6) -> F64Array: ...
def features(region: Region, beta: float, gamma: float, cx: float = 1.0, cy: float = 1.0) -> F64Array: ...
def interaction_matrix(
    region: Region, plane: Plane, beta: float, gamma: float, cx: float = 1.0, cy: float = 1.0
) -> F64Array: ...
def tahri_features(region: Region, pair: tuple[int, int], a_star: float, z_star: float) -> F64Array: ...
def tahri_interaction(
    region: Region, plane: Plane, pair: tuple[int, int], a_star: float, z_star: float
) -> F64Array: ...

class TiltEstimator:
    """(beta, gamma) from an image's moments, by a network file."""

    @staticmethod
    def load(path_or_name: PathOrStr) -> TiltEstimator: ...
    def estimate(self, region: Region) -> tuple[float, float]: ...
    def estimate_image(
        self,
        image: ArrayLike,
        camera: Camera | None = None,
        threshold: int = 127,
        density: Density = "grey",
    ) -> tuple[float, float]: ...
    def network(self, x: Sequence[float]) -> tuple[float, float]: ...
    @property
    def inputs(self) -> list[str]: ...
    @property
    def target(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def moment_order(self) -> int: ...
    @property
    def range_deg(self) -> float: ...
    def save(self, path: PathOrStr) -> None: ...

class Grid:
    """A tilt-training grid: one row per (beta, gamma) view."""

    @staticmethod
    def load(path: PathOrStr) -> Grid: ...
    @property
    def columns(self) -> list[str]: ...
    @property
    def data(self) -> F64Array: ...
    def column(self, name: str) -> F64Array: ...
    @property
    def spec(self) -> dict[str, Any]: ...
    def to_csv(self) -> str: ...
    def save(self, path: PathOrStr) -> None: ...
    def __len__(self) -> int: ...

def grid(
    target: TargetSpec,
    range_deg: float = 40.0,
    step_deg: float = 1.0,
    depth_m: float = 0.1,
    renderer: MomentRenderer = "exact",
    supersample: int = 4,
    recentre: bool = False,
    extra_depths: Sequence[float] = (),
    extra_step_deg: float = 2.0,
    extra_range_deg: float | None = None,
    camera: Camera | None = None,
) -> Grid: ...
def train(
    grid: Grid | PathOrStr,
    inputs: str | Sequence[str] | None = None,
    hidden: int = 40,
    seed: int = 1,
    validation: float = 0.15,
    max_epochs: int = 1000,
    max_fail: int = 6,
    time_limit_s: float = 50.0,
    table_step_deg: float = 1.0,
) -> TiltEstimator: ...
def pose(translation: Sequence[float] = (0.0, 0.0, 0.1), rotation_deg: Sequence[float] = (0.0, 0.0, 0.0)) -> F64Array: ...
def desired_pose(z_d_m: float = 0.1) -> F64Array: ...
def render(
    target: TargetSpec,
    c_T_o: ArrayLike,
    camera: Camera | None = None,
    supersample: int = 4,
    renderer: Renderer = "cpu",
) -> U8Array: ...
def run(
    scene: PathOrStr = "task1",
    method: Method = "nn",
    renderer: MomentRenderer = "auto",
    supersample: int = 15,
    net: PathOrStr | TiltEstimator | None = None,
    ideal_camera: bool = False,
) -> tuple[dict[str, F64Array], dict[str, Any]]: ...
def sweep(
    target: TargetSpec | None = None,
    methods: Sequence[Method] = ("nn",),
    n: int = 1000,
    seed: int = 1,
    renderer: MomentRenderer = "auto",
    supersample: int = 15,
    net: PathOrStr | TiltEstimator | None = None,
) -> dict[str, Any]: ...
