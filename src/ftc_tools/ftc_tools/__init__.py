"""Command line (scripts/ftc): run scenarios through the node graph, record MCAP bags (rosbag2 layout), metrics, replay and offline reprocessing."""
