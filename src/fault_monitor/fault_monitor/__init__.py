"""Residual-threshold fault monitor that switches in rear-wheel steering (seed 001) as a pure module and an rclpy node."""
