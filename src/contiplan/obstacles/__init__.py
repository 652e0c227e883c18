"""Obstacles: scene model, clearance of the robot body, and the local posture adjustment."""

from contiplan.obstacles.adjustment import PostureAdjuster, check_start_clearance
from contiplan.obstacles.clearance import (
    CLEARANCE_SAMPLES,
    body_clearance,
    body_clearances,
    clearance_profile,
    point_distances,
)
from contiplan.obstacles.loading import (
    load_mesh,
    load_points,
    load_scene,
    load_voxels,
    scene_from_dict,
    shipped_scene_names,
    voxel_cloud,
)
from contiplan.obstacles.scene import Box, Capsule, Mesh, PointCloud, Scene, Sphere

__all__ = [
    "CLEARANCE_SAMPLES",
    "Box",
    "Capsule",
    "Mesh",
    "PointCloud",
    "PostureAdjuster",
    "Scene",
    "Sphere",
    "body_clearance",
    "body_clearances",
    "check_start_clearance",
    "clearance_profile",
    "load_mesh",
    "load_points",
    "load_scene",
    "load_voxels",
    "point_distances",
    "scene_from_dict",
    "shipped_scene_names",
    "voxel_cloud",
]
