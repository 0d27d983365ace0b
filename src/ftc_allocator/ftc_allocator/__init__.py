"""Orientated tyre-force allocation to four in-wheel motors (seed 000 eqs 23-32) as a pure module and an rclpy node."""
