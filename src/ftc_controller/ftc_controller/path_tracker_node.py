"""Path tracker node: :class:`ftc_controller.path_tracker.PathTracker` on the graph.

Per lockstep period it takes the localisation odometry of one stamp and, with the newest
reference path (/reference/path, received once), publishes the PathMeasurement with that
stamp, which every path follower of the configuration reads.
"""
from __future__ import annotations

from ftc_common.stage_node import run_stage, stage_node_class
from ftc_controller.stages import PATH_TRACKER

PathTrackerNode = stage_node_class(PATH_TRACKER, "PathTrackerNode")


def main(args=None) -> int:
    return run_stage(PathTrackerNode, PATH_TRACKER.name, args)


if __name__ == "__main__":
    raise SystemExit(main())
