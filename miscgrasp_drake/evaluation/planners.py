"""The benchmark's planners: re-exported from :mod:`miscgrasp_drake.planning`, where the one
planner contract (``Observation`` → ranked grasps) and the planners live for the diagram and
the benchmark alike. Kept so that ``evaluation.planners`` imports keep working."""

from miscgrasp_drake.planning import (
    DEFAULT_RESOLUTION,
    DEFAULT_TRUNCATION_VOXELS,
    FunctionPlanner,
    NetworkPlanner,
    Observation,
    Planner,
    TopDownPlanner,
    network_planner,
    observation_from_tsdf,
    planner_name,
    planner_resolution,
    planner_truncation,
    tsdf_surface,
)

__all__ = ["DEFAULT_RESOLUTION", "DEFAULT_TRUNCATION_VOXELS", "FunctionPlanner",
           "NetworkPlanner", "Observation", "Planner", "TopDownPlanner", "network_planner",
           "observation_from_tsdf", "planner_name", "planner_resolution", "planner_truncation",
           "tsdf_surface"]
