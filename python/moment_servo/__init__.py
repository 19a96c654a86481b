"""moment-servo: image-moment visual servoing of planar objects.

Moments, invariants and interaction matrices (``Region``, ``moments_polygon``,
``moments_image``, ``features``, ``interaction_matrix``), the paper's tilt
estimator (``TiltEstimator``, ``grid``, ``train``), renders (``render``) and
servo runs of the simulated PUMA 260 (``run``, ``sweep``), on numpy arrays.

Coordinates are normalized image coordinates x = (u - u0)/px, y = (v - v0)/py
(ViSP's convention), lengths metres, angles radians unless a name says
``_deg``, twists (vx, vy, vz, wx, wy, wz) in the camera frame.
"""

from ._native import (
    Camera,
    Grid,
    Region,
    TiltEstimator,
    __version__,
    central_moments,
    desired_pose,
    features,
    grid,
    interaction_matrix,
    moments_exact,
    moments_image,
    moments_polygon,
    pose,
    project,
    render,
    run,
    sweep,
    tahri_features,
    tahri_interaction,
    train,
)

__all__ = [
    "Camera",
    "Grid",
    "Region",
    "TiltEstimator",
    "__version__",
    "central_moments",
    "desired_pose",
    "features",
    "grid",
    "interaction_matrix",
    "moments_exact",
    "moments_image",
    "moments_polygon",
    "pose",
    "project",
    "render",
    "run",
    "sweep",
    "tahri_features",
    "tahri_interaction",
    "train",
]
