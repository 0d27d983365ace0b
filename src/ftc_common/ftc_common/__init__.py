"""Shared vehicle parameters, wheel naming, topic names and QoS, message conversions, the seed-000 design model and path geometry (pure python, no nodes)."""
