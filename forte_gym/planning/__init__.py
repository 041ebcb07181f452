"""Planning (Sec. V of the FORTE paper): the TSR guidance planner, the A* reference planner
(the w/o-TSR ablation), and the DWA and TEB-like local planners. Inputs are plain arrays in
the robot frame on the grid of :mod:`forte_gym.mapping.grid`."""
from __future__ import annotations

from forte_gym.planning.astar import AStarParams, AStarReferencePlanner, AStarResult
from forte_gym.planning.dwa import DWAParams, DWAPlanner, DWAResult
from forte_gym.planning.teb import TEBParams, TEBPlanner, TEBResult, TEBState
from forte_gym.planning.tsr import Candidate, TSRParams, TSRPlanner, TSRResult, select_guidance_path

__all__ = [
    "TSRParams", "TSRPlanner", "TSRResult", "Candidate", "select_guidance_path",
    "AStarParams", "AStarReferencePlanner", "AStarResult",
    "DWAParams", "DWAPlanner", "DWAResult",
    "TEBParams", "TEBPlanner", "TEBResult", "TEBState",
]
