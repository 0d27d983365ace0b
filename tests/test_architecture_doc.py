"""docs/architecture.md's graph block is the one the stage specs give (issue 11 item 1): the
stage table and the configurations' execution orders are generated from the specs, so the
document cannot drift from the code."""
from __future__ import annotations

from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / 'docs' / 'architecture.md'


def test_the_document_matches_the_specs():
    from ftc_tools.architecture import updated
    text = DOC.read_text()
    assert updated(text) == text, 'docs/architecture.md is out of date: run python -m ftc_tools.architecture'


def test_every_node_of_every_configuration_has_a_spec_that_its_node_runs():
    import importlib

    from ftc_tools.configurations import CONFIGURATIONS, stage_spec
    for config in CONFIGURATIONS.values():
        for node in config.nodes:
            spec = stage_spec(node.name)
            cls = getattr(importlib.import_module(node.module), node.cls)
            assert cls.spec is spec
            assert (spec.package, spec.config_file) == (node.package, node.config_file)


def test_a_changed_spec_shows_as_out_of_date(monkeypatch):
    import dataclasses

    from ftc_tools import architecture, configurations
    specs = configurations.stage_specs()
    moved = dict(specs, observer=dataclasses.replace(specs['observer'], summary='something else'))
    monkeypatch.setattr(configurations, 'stage_specs', lambda: moved)
    assert architecture.updated(DOC.read_text()) != DOC.read_text()


def test_an_input_nobody_publishes_is_refused():
    from ftc_common.stage_spec import In, Out, StageSpec, order_stages
    lonely = StageSpec(name='x', package='p', config_file='c', params={},
                       inputs=(In('a', '/ftc/state_estimate'),),
                       outputs=(Out('b', '/ftc/fault_estimate'),),
                       build=lambda p: None, step=lambda a, p, i: {})
    with pytest.raises(ValueError, match='/ftc/state_estimate'):
        order_stages([lonely], {'x': {}}, {'/sensors/imu'})
