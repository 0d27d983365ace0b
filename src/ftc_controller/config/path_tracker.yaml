# Path tracker node (ftc_controller/path_tracker_node.py): projects the localisation pose
# (/sensors/odom) onto the reference path (/reference/path, nav_msgs/Path, published once,
# transient local; rebuilt from its poses as docs/equations.md 1.12 says) and publishes the
# PathMeasurement every path follower reads (/sensors/path_measurement).
path_tracker:
  ros__parameters:
    reference_speed: 16.6667      # [m/s] speed target of the path measurement (nav_msgs/Path has none; scripts/ftc run sets the scenario's); read-only while running
