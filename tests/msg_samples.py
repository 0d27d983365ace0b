"""Build every ftc_msgs type with distinct non-default values, and compare messages field by field."""
from __future__ import annotations

import array
import importlib
from pathlib import Path

import numpy as np

MSGS_DIR = Path(__file__).resolve().parents[1] / "msgs" / "ftc_msgs"


def ftc_message_names() -> list[str]:
    """ROS names ('ftc_msgs/msg/X') of every .msg in the package, from the source tree."""
    return sorted(f"ftc_msgs/msg/{p.stem}" for p in (MSGS_DIR / "msg").glob("*.msg"))


def message_class(type_name: str):
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _basic_value(kind: str, seed: int):
    if kind == "boolean":
        return seed % 2 == 1
    if kind in ("float", "double"):
        return seed * 1.25 + 0.5
    if kind == "string":
        return f"value-{seed}"
    if kind.startswith(("int", "uint")) or kind in ("octet", "byte", "char"):
        return seed % 100 + 1
    raise NotImplementedError(kind)


def filled(cls, seed: int = 1):
    """An instance of ``cls`` with every field set to a value derived from ``seed`` (never its default)."""
    msg = cls()
    for i, (name, kind) in enumerate(cls.get_fields_and_field_types().items()):
        s = seed * 10 + i + 1
        fixed = kind.split("[")
        if len(fixed) == 2:  # fixed-size or bounded array, e.g. double[3]
            base, size = fixed[0], fixed[1].rstrip("]")
            n = int(size) if size and not size.startswith("<=") else 2
            value = [_basic_value(base, s + j) for j in range(n)]
            if base in ("float", "double"):
                value = np.array(value)
            setattr(msg, name, value)
        elif kind.startswith("sequence<"):
            base = kind[len("sequence<"):-1]
            setattr(msg, name, [_basic_value(base, s + j) for j in range(2)] if "/" not in base else [])
        elif "/" in kind:
            pkg, sub = kind.split("/")
            setattr(msg, name, filled(message_class(f"{pkg}/msg/{sub}"), s))
        else:
            setattr(msg, name, _basic_value(kind, s))
    return msg


def differences(a, b, prefix: str = "") -> list[str]:
    """Fields that differ between two messages of one type, as dotted names (empty if equal)."""
    out = []
    for name in a.get_fields_and_field_types():
        va, vb = getattr(a, name), getattr(b, name)
        if hasattr(va, "get_fields_and_field_types"):
            out += differences(va, vb, f"{prefix}{name}.")
        elif isinstance(va, (np.ndarray, array.array, list, tuple)):
            if list(np.asarray(va).tolist()) != list(np.asarray(vb).tolist()):
                out.append(f"{prefix}{name}: {va!r} != {vb!r}")
        elif va != vb:
            out.append(f"{prefix}{name}: {va!r} != {vb!r}")
    return out
