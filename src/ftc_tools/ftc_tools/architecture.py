"""The graph description of docs/architecture.md, generated from the stage specs.

Which stage reads and writes what exists once, in the :class:`ftc_common.stage_spec.StageSpec`
of each package; this module renders it (the stage table and each configuration's stages in
execution order) between the ``<!-- generated:... -->`` markers of docs/architecture.md.
``python -m ftc_tools.architecture [--check] [FILE]`` rewrites (or checks) that block;
``tests/test_architecture_doc.py`` fails when the file and the specs disagree.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

BEGIN = "<!-- generated:graph (python -m ftc_tools.architecture; do not edit by hand) -->"
END = "<!-- end generated:graph -->"


def _node_params(configuration) -> dict[str, dict]:
    """Each stage's config defaults with the configuration's own settings (for ``when``)."""
    from ftc_common.node_config import config_defaults

    return {n.name: {**config_defaults(n.package, n.config_file, n.name), **n.params}
            for n in configuration.nodes}


def render() -> str:
    """The generated block: the stage table and the configurations' execution orders."""
    from ftc_common import topics
    from ftc_common.stage_spec import order_stages
    from ftc_tools.configurations import CONFIGURATIONS, stage_specs
    from vehicle_sim import sim_io

    def short(topic: str) -> str:
        return f"`{topic}`"

    lines = [BEGIN, "", "| stage (node) | package | reads at t_k | reads from t_k-1 | writes |",
             "| --- | --- | --- | --- | --- |"]
    for spec in stage_specs().values():
        current = ", ".join(short(i.topic) + (" (when enabled)" if i.when else "")
                            + (" (published once: the newest)" if i.latched else "")
                            for i in spec.inputs if not i.previous)
        previous = ", ".join(short(i.topic) for i in spec.inputs if i.previous) or "-"
        writes = ", ".join(short(o.topic) for o in spec.outputs)
        lines.append(f"| `{spec.name}`: {spec.summary} | {spec.package} | {current} | "
                     f"{previous} | {writes} |")
    sensors = ", ".join(short(t) for t in sim_io.SENSOR_TOPICS)
    commands = ", ".join(short(t) for t in sim_io.COMMAND_TOPICS)
    controllers = ", ".join(short(t) for t in sim_io.CONTROLLER_COMMAND_TOPICS)
    lines += ["", f"The simulator publishes what a vehicle gives, {sensors} for each sample t_k "
              f"and {short(topics.REFERENCE_PATH)} once (and `/clock` and the ground truth), "
              f"and reads {commands}, which the command gate "
              f"(`command_gate`, in every graph) publishes: the controllers' {controllers} "
              "passed on unchanged, or its safe command when they fall silent.", "",
              "| configuration | stages in execution order (each after the topics it reads) |",
              "| --- | --- |"]
    specs = stage_specs()
    for name, config in CONFIGURATIONS.items():
        params = _node_params(config)
        ordered = order_stages([specs[n.name] for n in config.nodes], params,
                               set(sim_io.SENSOR_TOPICS))
        lines.append(f"| `{name}` | " + " -> ".join(f"`{s.name}`" for s in ordered) + " |")
    lines += ["", END]
    return "\n".join(lines)


def updated(text: str) -> str:
    """``text`` with its generated block replaced by :func:`render`'s."""
    if BEGIN not in text or END not in text:
        raise ValueError(f"no generated block ({BEGIN} ... {END})")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + render() + tail


def default_file() -> Path:
    return Path(__file__).resolve().parents[3] / "docs" / "architecture.md"


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ftc_tools.architecture",
                                     description="Regenerate the node-graph block of docs/architecture.md "
                                                 "from the stage specs.")
    parser.add_argument("file", nargs="?", type=Path, help="default: docs/architecture.md of this checkout")
    parser.add_argument("--check", action="store_true", help="only say whether the file is up to date")
    args = parser.parse_args(argv)
    path = args.file or default_file()
    try:
        text = path.read_text()
        new = updated(text)
    except (OSError, ValueError) as err:
        print(f"architecture: {path}: {err}", file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print(f"{path} is out of date: run python -m ftc_tools.architecture", file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
