"""Scan -> OGM, frames and scan alignment, Bayesian static map, grid transform (paper Sec. IV)."""
from forte_gym.mapping.alignment import (
    align_scans,
    align_scans_multi,
    forte_prediction_frame,
    scope_prediction_frames,
)
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import HistoryBuffer
from forte_gym.mapping.ogm import default_angles, points_to_ogm, scan_to_points, scans_to_ogm
from forte_gym.mapping.pipeline import ForteInputs, prepare_forte_inputs, prepare_scope_inputs
from forte_gym.mapping.static_map import StaticMapParams, bayesian_static_map
from forte_gym.mapping.transform import transform_grids

__all__ = [
    "DEFAULT_GRID",
    "ForteInputs",
    "GridSpec",
    "HistoryBuffer",
    "StaticMapParams",
    "align_scans",
    "align_scans_multi",
    "bayesian_static_map",
    "default_angles",
    "forte_prediction_frame",
    "points_to_ogm",
    "prepare_forte_inputs",
    "prepare_scope_inputs",
    "scan_to_points",
    "scans_to_ogm",
    "scope_prediction_frames",
    "transform_grids",
]
