"""Path-following controllers: baseline follower, upper-layer sliding-mode controller (seed 000 eqs 17-22) and rear-steer flatness/backstepping control (seed 001)."""
