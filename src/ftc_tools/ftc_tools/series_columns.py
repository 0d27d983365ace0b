"""The per-sample series of a headless run (:class:`ftc_tools.headless.HeadlessRun`), as
(name, columns) in the order both headless loops write a sample: the generic loop
(``headless._sample``) and the compiled one (:mod:`ftc_tools.fused_loop`)."""
from __future__ import annotations

SERIES_COLUMNS: tuple[tuple[str, int], ...] = (
    ('t', 1), ('lateral_offset', 1), ('heading_error', 1), ('sideslip', 1), ('yaw_rate', 1),
    ('vx', 1), ('curvature', 1), ('front_steer_angle', 1), ('rear_steer_angle', 1),
    ('x', 1), ('y', 1), ('applied_torque', 4), ('fault_yaw_moment', 1), ('fault_steer_error', 1),
    ('sensed_lateral_offset', 1), ('sensed_heading_error', 1), ('sensed_speed', 1),
    ('sensed_curvature', 1), ('sensed_yaw_rate', 1), ('sensed_position', 2),
    ('sensed_front_steer', 1), ('reported_torque', 4), ('x_hat', 4), ('output_error', 3),
    ('g_hat', 4), ('yaw_moment_cmd', 1), ('front_steer_cmd', 1), ('wheel_torque_cmd', 4),
    ('kf', 1), ('yaw_moment_achieved', 1), ('rear_steer_active', 1), ('rear_steer_ref', 1),
    ('rear_steer_torque', 1), ('alarm', 1))
#: values per sample
WIDTH = sum(width for _, width in SERIES_COLUMNS)
