"""Sliding-mode state observer, Luenberger baseline and time-delay fault estimator (seed 000 eqs 11-16) as pure modules and rclpy nodes."""
