"""Node parameter files (pure: no rclpy), shared by the nodes and the offline tools.

Every node's defaults live in ``share/<package>/config/<file>.yaml`` under
``<node>: ros__parameters:``; a run's overrides in ``DIR/params/<node>.yaml`` (the same shape).
"""
from __future__ import annotations

from pathlib import Path


def config_path(package: str, filename: str) -> Path:
    """``share/<package>/config/<filename>`` of the installed package."""
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(package)) / "config" / filename


def read_ros_parameters(path: str | Path, node_name: str, required: bool = True) -> dict:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a parameter YAML file."""
    import yaml
    data = yaml.safe_load(Path(path).read_text()) or {}
    section = data.get(node_name, data.get("/**"))
    if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
        if required:
            raise ValueError(f"{path}: no '{node_name}: ros__parameters:' section")
        return {}
    return dict(section["ros__parameters"])


def config_defaults(package: str, filename: str, node_name: str) -> dict:
    """The default parameters of ``node_name`` from its package's config YAML."""
    return read_ros_parameters(config_path(package, filename), node_name)


def dataclass_from_params(cls, p: dict, **extra):
    """``cls(**...)`` from the node parameters named like its fields (lists become tuples).

    The pure parameter dataclass validates the values and raises ValueError with the reason,
    which the node reports at startup (arrays have no range in a ROS descriptor).
    """
    import dataclasses
    names = {f.name for f in dataclasses.fields(cls)}
    values = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in p.items() if k in names}
    values.update(extra)
    return cls(**values)
