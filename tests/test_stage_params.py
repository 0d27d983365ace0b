"""One home per parameter (issue 11 item 4): each stage parameter is declared once, with its
description, unit and range, in its algorithm's parameter dataclass (``ftc_common.params.param``)
or, for what only the node takes (vehicle, period, ...), in the stage spec; the node's ROS
descriptors come from there, and the package's config YAML (the ROS-side defaults) is checked
against it here."""
from __future__ import annotations

import dataclasses

import pytest

from ftc_common.node_config import config_defaults
from ftc_common.params import PARAM_KEY
from ftc_tools.configurations import stage_specs

SPECS = stage_specs()


def _dataclasses_of(spec):
    """The parameter dataclasses whose fields the spec's descriptors come from."""
    import importlib
    module = importlib.import_module(f'{spec.package}.stages')
    out = []
    for value in vars(module).values():
        if dataclasses.is_dataclass(value) and isinstance(value, type) and any(
                PARAM_KEY in f.metadata and f.metadata[PARAM_KEY] is spec.params.get(f.name)
                for f in dataclasses.fields(value)):
            out.append(value)
    return out


@pytest.mark.parametrize('name', sorted(SPECS))
def test_the_yaml_declares_exactly_the_stage_parameters(name):
    spec = SPECS[name]
    yaml_values = config_defaults(spec.package, spec.config_file, spec.name)
    yaml_values.pop('use_sim_time', None)
    assert set(yaml_values) == set(spec.params), (
        f'{spec.config_file}: extra {sorted(set(yaml_values) - set(spec.params))}, '
        f'missing {sorted(set(spec.params) - set(yaml_values))}')


@pytest.mark.parametrize('name', sorted(SPECS))
def test_yaml_defaults_equal_the_dataclass_defaults_and_fit_their_descriptors(name):
    spec = SPECS[name]
    yaml_values = config_defaults(spec.package, spec.config_file, spec.name)
    checked = 0
    for cls in _dataclasses_of(spec):
        for f in dataclasses.fields(cls):
            if PARAM_KEY not in f.metadata or f.metadata[PARAM_KEY] is not spec.params.get(f.name) \
                    or f.name == 'mu_road':
                continue   # not this stage's parameter; mu_road: set from the scenario
            got = yaml_values[f.name]
            got = tuple(got) if isinstance(got, list) else got
            if f.default is None:
                assert got == 0.0, f'{f.name}: "off" is 0 in a ROS parameter (no None)'
            else:
                assert got == f.default, f'{spec.config_file}: {f.name} = {got!r}, {cls.__name__} default {f.default!r}'
            checked += 1
    for key, desc in spec.params.items():
        value = yaml_values[key]
        if desc.choices:
            assert value in desc.choices, (key, value, desc.choices)
        if desc.lo is not None and not isinstance(value, bool):
            assert desc.lo <= value <= desc.hi, (key, value, desc.lo, desc.hi)
    assert checked >= min(2, len(spec.params)), f'{name}: its descriptors should come from its dataclass'


def test_the_execution_yaml_equals_its_dataclass():
    """ftc_common/config/stage_execution.yaml: the defaults of StageExecution, every
    parameter once, each within its descriptor (one home per parameter)."""
    from ftc_common.params import param_defaults, param_specs
    from ftc_common.stage_spec import StageExecution

    yaml_values = config_defaults('ftc_common', 'stage_execution.yaml', 'stage_execution')
    assert yaml_values == param_defaults(StageExecution)
    for key, desc in param_specs(StageExecution).items():
        value = yaml_values[key]
        assert (value in desc.choices) if desc.choices else desc.lo <= value <= desc.hi, key


def test_a_yaml_default_that_differs_from_the_dataclass_is_caught(monkeypatch):
    import ftc_common.node_config as node_config
    real = node_config.config_defaults

    def drifted(package, filename, node):
        values = real(package, filename, node)
        if node == 'smc_controller':
            values['wn'] = 3.0
        return values

    monkeypatch.setitem(globals(), 'config_defaults', drifted)
    with pytest.raises(AssertionError, match='wn = 3.0'):
        test_yaml_defaults_equal_the_dataclass_defaults_and_fit_their_descriptors('smc_controller')


def test_every_descriptor_says_what_the_parameter_is():
    for spec in SPECS.values():
        for key, desc in spec.params.items():
            assert len(desc.description) >= 8, (spec.name, key)
            if desc.lo is not None:
                assert desc.hi is not None and desc.lo < desc.hi, (spec.name, key)
