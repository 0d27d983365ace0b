"""Every ftc_msgs type round-trips through rclpy's serializer and through rosbags' CDR codec.

rosbags learns the types from the .msg text (as a bag reader on another machine would), so a
mismatch between the generated code and the text shipped in the package shows here.
"""
from __future__ import annotations

import numpy as np
import pytest

from msg_samples import MSGS_DIR, differences, filled, ftc_message_names, message_class

NAMES = ftc_message_names()


@pytest.fixture(scope="module")
def typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted((MSGS_DIR / "msg").glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"ftc_msgs/msg/{path.stem}"))
    store.register(types)
    return store


@pytest.mark.parametrize("name", NAMES)
def test_rclpy_serialization_round_trip(name):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = message_class(name)
    msg = filled(cls, seed=7)
    back = deserialize_message(serialize_message(msg), cls)
    assert differences(msg, back) == []


def _assert_same(ros_msg, rb_msg, prefix=""):
    for field in ros_msg.get_fields_and_field_types():
        a, b = getattr(ros_msg, field), getattr(rb_msg, field)
        if hasattr(a, "get_fields_and_field_types"):
            _assert_same(a, b, f"{prefix}{field}.")
        else:
            assert np.asarray(a).tolist() == np.asarray(b).tolist(), f"{prefix}{field}"


@pytest.mark.parametrize("name", NAMES)
def test_rosbags_cdr_round_trip(name, typestore):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = message_class(name)
    msg = filled(cls, seed=11)
    raw = serialize_message(msg)
    decoded = typestore.deserialize_cdr(raw, name)   # rclpy bytes -> rosbags
    _assert_same(msg, decoded)
    back = deserialize_message(bytes(typestore.serialize_cdr(decoded, name)), cls)  # and back
    assert differences(msg, back) == []
