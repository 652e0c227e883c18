"""contiplan: head-following motion planning for extensible, bendable continuum robots.

Units are mm and rad throughout. Configurations are ``[L_1..L_n, phi_1..phi_n, theta_1..theta_n]``.
"""

from contiplan.errors import ContiplanError
from contiplan.kinematics import (
    BUILTIN_ROBOTS,
    Robot,
    Segment,
    backbone_points,
    fit_configuration,
    forward_kinematics,
    load_robot,
)
from contiplan.paths import Path, load_path
from contiplan.planners import (
    PAHF,
    Outcome,
    Planner,
    TrackResult,
    make_planner,
    planner_names,
    track,
)

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_ROBOTS",
    "PAHF",
    "ContiplanError",
    "Outcome",
    "Path",
    "Planner",
    "Robot",
    "Segment",
    "TrackResult",
    "__version__",
    "backbone_points",
    "fit_configuration",
    "forward_kinematics",
    "load_path",
    "load_robot",
    "make_planner",
    "planner_names",
    "track",
]
