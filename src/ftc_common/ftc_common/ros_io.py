"""ROS glue shared by every node: QoS profiles, time and message conversions.

The one source of truth for how a topic's QoS is set and how arrays in WHEELS order become
named ftc_msgs/WheelValues fields. Needs rclpy; pure modules must not import this.
"""
from __future__ import annotations

import importlib
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from ftc_msgs.msg import WheelValues
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ftc_common import topics
from ftc_common.wheels import WHEELS

#: Control and sensor streams: reliable, deep enough that a lockstep burst is not dropped
#: before a slower subscriber (the recorder) reads it.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: Published-once data (reference path, done marker, fault events): late joiners get it.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Recorder subscriptions: deeper still, it takes bursts from every topic at once.
RECORDER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
RECORDER_LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                  reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)


def qos_for(topic: str) -> QoSProfile:
    """The QoS every publisher and subscriber of ``topic`` uses."""
    return LATCHED_QOS if topic in topics.LATCHED else STREAM_QOS


def message_class(type_name: str) -> type:
    """Python class of a ROS type name such as ``ftc_msgs/msg/WheelTorques``."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def time_from_seconds(t: float) -> Time:
    """builtin_interfaces/Time of ``t`` seconds (rounded to the nanosecond)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds_from_time(stamp: Time) -> float:
    """Seconds of a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def nanoseconds_from_time(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (exact; the lockstep key)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def wheel_values(values: Sequence[float] | np.ndarray) -> WheelValues:
    """ftc_msgs/WheelValues from four values in WHEELS order."""
    if len(values) != len(WHEELS):
        raise ValueError(f"expected {len(WHEELS)} wheel values ({', '.join(WHEELS)}), got {len(values)}")
    return WheelValues(**{name: float(v) for name, v in zip(WHEELS, values)})


def wheel_array(msg: WheelValues) -> np.ndarray:
    """Four values in WHEELS order from an ftc_msgs/WheelValues."""
    return np.array([getattr(msg, name) for name in WHEELS], dtype=float)
