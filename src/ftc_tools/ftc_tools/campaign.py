"""
Fault-detection campaigns (issue 6): many headless runs with random faults, three detectors
scored on the same held-out runs with seed 002's frame metrics.

``scripts/ftc campaign [--runs N] [--workers K] [--seed S] [--campaign FILE]`` draws N runs
from a campaign file (default ``ftc_tools/config/campaign.yaml``: base scenarios, sensor
noise, fault kinds with weights and magnitude ranges, onset range, fault-free share), runs
each through :func:`ftc_tools.headless.run_headless` (the node graph's own stage functions,
no ROS) over K worker processes (``--backend dask [--address ADDR]``: on a Dask cluster,
:mod:`ftc_tools.dask_backend`), and writes to the output directory:

* ``runs.csv``: one row per run (what was drawn, incl. the configuration and operating point,
  its physical demand (:func:`physical_demand`), the run's path-following outcome, and per
  detector: alarm time, delay, false alarm, frame counts);
* ``series.npz``: the control-rate residuals and the 20 Hz frame features of every run
  (what the detectors see; ``scripts/ftc report`` re-scores them for its threshold sweeps);
* ``summary.json`` / ``summary.md``: per detector, over the held-out runs: seed 002's FD
  rate, FD time and loss rate (docs/equations.md 3.4, :mod:`fault_monitor.detection`), frame
  false-positive rate, run detection rate, false-alarm rate, median / p95 delay;
* ``tree.txt``: the trained tree and its feature importances; ``campaign.yaml``: the campaign
  file used, with the seed and run count (so the directory says how to reproduce it);
* ``crashes/run-<i>.txt``: the traceback of every run that raised. A crashed run does not end
  the campaign: it is listed in runs.csv (``crashed`` true, no outcome), counted in
  summary.json (``runs_crashed``, ``crashes``) and summary.md, and left out of the scoring
  (no series; the detectors are trained, calibrated and scored on the other runs).

Envelope (issue 13 item 3): a campaign file may list several configurations (one drawn per run)
and an ``envelope`` section that draws the speed, the road friction and plant-only mass and
yaw-inertia scales (:class:`Envelope`; ``config/envelope.yaml`` ships one over all five
configurations); summary.json/.md then add the path following per configuration, feasible and
infeasible draws apart (:func:`envelope_summary`).

Detectors (all latched, evaluated on the recorded series with the pure code of
``fault_monitor``):

1. ``residual``: seed 001's monitor rule on |r| = |e| of the sensed path projection
   (:func:`fault_monitor.detection.first_alarm_index`, ResidualMonitor's rule);
2. ``g_hat``: the same rule on seed 000's ||g_hat|| (the fault estimator's output);
3. ``tree``: :class:`fault_monitor.tree_detector.TreeDetector` (weighted Gini, seed 002's
   DFTL) on the frame features of :mod:`fault_monitor.features`, trained on the runs of the
   'train' split and scored on the others.

Reproducible: run i's draws come from ``numpy.random.default_rng([seed, i])`` alone and each
run is deterministic, so the rows do not depend on the number of workers or their order
(wall times aside). Ctrl-C keeps the finished runs: they are scored and written as a partial
campaign.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import multiprocessing
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

import numpy as np
import yaml

from fault_monitor import detection
from fault_monitor.features import (DETECTION_FEATURES, FEATURES, frame_features, frame_labels,
                                    frame_stride)
from fault_monitor.isolation import Isolation, IsolationTree, class_label, isolate_run
from fault_monitor.tree_detector import TreeDetector, TreeParams
from ftc_common.wheels import WHEELS
from ftc_tools.progress import ProgressLine
from vehicle_sim.faults import FAULT_KINDS, FaultSpec

DETECTORS = ('residual', 'g_hat', 'tree')
#: the configuration's own monitor acting in the loop (its alarm as the run's stage raised it:
#: the shipped learned detector in learned_ftc, the threshold monitor in active/combined_ftc);
#: scored beside the others on the runs whose configuration has one
ONLINE = 'online'
#: Lines of the summary table: (DetectorSummary field, header, format).
SUMMARY_COLUMNS = (
    ('fd_rate_pct', 'FD rate %', '{:.2f}'), ('loss_rate_pct', 'loss rate %', '{:.2f}'),
    ('fd_time_per_frame_us', 'FD time us/frame', '{:.2f}'),
    ('frame_false_positive_pct', 'frame FP %', '{:.2f}'),
    ('detection_rate_pct', 'detected runs %', '{:.1f}'),
    ('false_alarm_rate_pct', 'false-alarm runs %', '{:.1f}'),
    ('median_delay_s', 'median delay s', '{:.3f}'), ('p95_delay_s', 'p95 delay s', '{:.3f}'),
    ('observable_detection_rate_pct', 'detected observable %', '{:.1f}'),
    ('observable_median_delay_s', 'median after obs. s', '{:.3f}'),
    ('observable_p95_delay_s', 'p95 after obs. s', '{:.3f}'))


class CampaignError(ValueError):
    """A campaign file or option that cannot be used; the message is one sentence."""


def default_campaign_file() -> Path:
    """The shipped campaign file: the installed share first, then the source tree."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('ftc_tools')) / 'config' / 'campaign.yaml')
    except Exception:   # ament_index_python missing, or the package is not installed
        pass
    candidates.append(Path(__file__).resolve().parents[1] / 'config' / 'campaign.yaml')
    return next((c for c in candidates if c.is_file()), candidates[-1])


def resolve_campaign_file(path: Optional[str | Path] = None) -> Path:
    """The campaign file ``path`` names: a file, or a shipped campaign's name (``envelope``
    for ``config/envelope.yaml`` beside :func:`default_campaign_file`); None: the default."""
    if path is None:
        return default_campaign_file()
    file = Path(path)
    if not file.is_file() and file.suffix == '' and len(file.parts) == 1:
        shipped = default_campaign_file().parent / f'{file.name}.yaml'
        if shipped.is_file():
            return shipped
    return file


def shipped_campaigns() -> list[str]:
    """Names of the shipped campaign files (``--campaign NAME``)."""
    names = []
    for file in sorted(default_campaign_file().parent.glob('*.yaml')):
        try:
            data = yaml.safe_load(file.read_text())
        except (OSError, yaml.YAMLError):
            continue
        if isinstance(data, Mapping) and {'scenarios', 'faults'} <= set(data):
            names.append(file.stem)
    return names


# --- the campaign file -----------------------------------------------------------------------

@dataclass(frozen=True)
class FaultChoice:
    """How one fault kind is drawn: weight, targets, magnitude range, sign, frequency range."""

    kind: str
    weight: float
    targets: tuple[str, ...]
    magnitude: tuple[float, float]
    either_sign: bool = False
    frequency_hz: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class ThresholdDetector:
    """
    A debounced threshold alarm (``residual``, ``g_hat``; for ``tree`` the threshold on
    P(faulty) per frame). ``threshold`` None: calibrated on the training runs' healthy
    samples (:func:`fault_monitor.detection.calibrated_threshold`, times 1 + ``margin``).
    """

    threshold: Optional[float]
    debounce: int
    margin: float = 0.0


@dataclass(frozen=True)
class Envelope:
    """
    The operating point drawn per run (campaign file key ``envelope``; a range None keeps the
    base scenario's value): ``speed_mps`` replaces the scenario's speed (its path lengthened at
    its end, :func:`vehicle_sim.scenario.at_speed`), ``mu`` the road friction (plant and
    controllers, as a scenario's ``mu``), ``plant_mass_scale`` and ``plant_yaw_inertia_scale``
    scale the plant's m and Iz only (``vehicle.plant_overrides``: the controllers keep the
    nominal vehicle). A draw is feasible when the reference's peak lateral acceleration at the
    drawn speed is at most ``feasible_demand`` x mu g (:func:`physical_demand`).
    """

    speed_mps: Optional[tuple[float, float]] = None
    mu: Optional[tuple[float, float]] = None
    plant_mass_scale: Optional[tuple[float, float]] = None
    plant_yaw_inertia_scale: Optional[tuple[float, float]] = None
    feasible_demand: float = 1.0

    @property
    def drawn(self) -> bool:
        return any(r is not None for r in (self.speed_mps, self.mu, self.plant_mass_scale,
                                            self.plant_yaw_inertia_scale))


@dataclass(frozen=True)
class SensorDraws:
    """
    Sensor realism drawn per run (campaign file key ``sensor_draws``): ``noise_scale`` multiplies
    every noise standard deviation of the campaign's ``sensors`` (uniform in the range), and
    ``biases`` draws a constant bias per named channel (``<channel>_bias`` of
    :class:`vehicle_sim.sensors.SensorConfig`, uniform in its range, replacing the ``sensors``
    value). Empty: every run has the campaign's ``sensors`` as they are.
    """

    noise_scale: Optional[tuple[float, float]] = None
    biases: tuple[tuple[str, tuple[float, float]], ...] = ()

    @property
    def drawn(self) -> bool:
        return self.noise_scale is not None or bool(self.biases)


ENVELOPE_RANGES = {'speed_mps': (1.0, 50.0), 'mu': (0.05, 1.5), 'plant_mass_scale': (0.2, 5.0),
                   'plant_yaw_inertia_scale': (0.2, 5.0)}


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign file (field meanings in config/campaign.yaml).

    ``configurations``: the loops the runs drive, one drawn per run (uniformly) when there
    are several; ``configuration`` names them for the tables (the single one, or the list)."""

    configuration: str
    fault_free_fraction: float
    train_fraction: float
    onset_s: tuple[float, float]
    min_fault_s: float
    scenarios: tuple[str, ...]
    sensors: Mapping[str, float]
    faults: tuple[FaultChoice, ...]
    residual: ThresholdDetector
    g_hat: ThresholdDetector
    tree: TreeParams
    tree_threshold: ThresholdDetector      # P(faulty) threshold, debounce in frames
    arm_s: float = 1.0                     # [s] detectors judge samples from this time on
    source: str = ''
    configurations: tuple[str, ...] = ()
    envelope: Envelope = Envelope()
    sensor_draws: SensorDraws = SensorDraws()

    def __post_init__(self) -> None:
        if not self.configurations:
            object.__setattr__(self, 'configurations', (self.configuration,))


def _fail(where: str, what: str) -> None:
    raise CampaignError(f'{where}: {what}')


def _number(where: str, value: Any, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        _fail(where, f'{value!r} is not a number in [{lo:g}, {hi:g}]')
    return float(value)


def _range(where: str, value: Any, lo: float, hi: float) -> tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        _fail(where, f'expected [min, max], got {value!r}')
    a, b = (_number(where, v, lo, hi) for v in value)
    if a > b:
        _fail(where, f'min {a:g} exceeds max {b:g}')
    return a, b


def _keys(where: str, mapping: Any, allowed: Iterable[str], required: Iterable[str] = ()) -> dict:
    if not isinstance(mapping, Mapping):
        _fail(where, f'expected a mapping, got {type(mapping).__name__}')
    allowed = tuple(allowed)
    unknown = sorted(set(map(str, mapping)) - set(allowed))
    if unknown:
        _fail(where, f"unknown key(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")
    missing = [k for k in required if k not in mapping]
    if missing:
        _fail(where, f"missing key(s) {', '.join(missing)}")
    return dict(mapping)


def load_campaign(path: Optional[str | Path] = None) -> CampaignConfig:
    """Read and validate a campaign file (default :func:`default_campaign_file`)."""
    from ftc_tools import configurations
    from vehicle_sim.scenario import ScenarioError, at_speed, load_scenario
    from vehicle_sim.sensors import SensorConfig

    file = resolve_campaign_file(path)
    name = str(file)
    if not file.is_file():
        _fail(name, f"no such campaign file; shipped campaigns: {', '.join(shipped_campaigns())}")
    try:
        data = yaml.safe_load(file.read_text())
    except yaml.YAMLError as err:
        _fail(name, f'not valid YAML ({str(err).splitlines()[0]})')
    top = _keys(name, data, ('configuration', 'fault_free_fraction', 'train_fraction', 'onset_s',
                             'min_fault_s', 'scenarios', 'sensors', 'faults', 'detectors',
                             'envelope', 'sensor_draws'),
                ('configuration', 'scenarios', 'faults'))
    conf = top['configuration']
    confs = conf if isinstance(conf, list) else [conf]
    if not confs or len(set(map(str, confs))) != len(confs):
        _fail(f'{name}: configuration', f'{conf!r}: expected a name or a list of distinct names')
    for c in confs:
        if c not in configurations.CONFIGURATIONS:
            _fail(f'{name}: configuration', f"{c!r} is unknown; allowed: "
                  f"{', '.join(configurations.CONFIGURATIONS)}")
    env_in = _keys(f'{name}: envelope', top.get('envelope') or {},
                   tuple(ENVELOPE_RANGES) + ('feasible_demand',))
    envelope = Envelope(
        **{k: _range(f'{name}: envelope.{k}', v, *ENVELOPE_RANGES[k])
           for k, v in env_in.items() if k != 'feasible_demand'},
        feasible_demand=_number(f'{name}: envelope.feasible_demand',
                                env_in.get('feasible_demand', 1.0), 0.05, 10.0))
    scenarios = top['scenarios']
    if not (isinstance(scenarios, list) and scenarios and all(isinstance(s, str) for s in scenarios)):
        _fail(f'{name}: scenarios', 'expected a non-empty list of scenario names or paths')
    for s in scenarios:
        try:
            sc = load_scenario(s)
            if envelope.speed_mps is not None:   # every path must reach the fastest drive
                at_speed(sc, envelope.speed_mps[1])
        except ScenarioError as err:
            _fail(f'{name}: scenarios', str(err))
    sensors = top.get('sensors') or {}
    sensor_fields = [f.name for f in dataclasses.fields(SensorConfig)]
    _keys(f'{name}: sensors', sensors, sensor_fields)
    for key, value in sensors.items():
        _number(f'{name}: sensors.{key}', value, -1e3 if key.endswith('_bias') else 0.0, 1e3)
    bias_fields = [f for f in sensor_fields if f.endswith('_bias')]
    draws_in = _keys(f'{name}: sensor_draws', top.get('sensor_draws') or {},
                     ['noise_scale', *bias_fields])
    sensor_draws = SensorDraws(
        noise_scale=_range(f'{name}: sensor_draws.noise_scale', draws_in['noise_scale'], 0.0, 100.0)
        if 'noise_scale' in draws_in else None,
        biases=tuple((k, _range(f'{name}: sensor_draws.{k}', v, -1e3, 1e3))
                     for k, v in draws_in.items() if k != 'noise_scale'))
    faults_in = _keys(f'{name}: faults', top['faults'], FAULT_KINDS)
    if not faults_in:
        _fail(f'{name}: faults', 'lists no fault kind')
    faults = []
    for kind, spec in faults_in.items():
        where = f'{name}: faults.{kind}'
        spec = _keys(where, spec or {}, ('weight', 'targets', 'magnitude', 'either_sign',
                                         'frequency_hz'), ('targets',))
        allowed_targets, (lo, hi), _ = FAULT_KINDS[kind]
        targets = spec['targets']
        if not (isinstance(targets, list) and targets and set(targets) <= set(allowed_targets)):
            _fail(f'{where}.targets', f"{targets!r}; allowed: a list of {', '.join(allowed_targets)}")
        if 'magnitude' in spec:
            magnitude = _range(f'{where}.magnitude', spec['magnitude'], lo, hi)
        elif lo == hi:      # kinds without a magnitude (steer_stuck, motor_dead)
            magnitude = (lo, hi)
        else:
            _fail(f'{where}.magnitude', f'missing; allowed range [{lo:g}, {hi:g}]')
        freq = (0.0, 0.0)
        if kind == 'dynamic_input':
            freq = _range(f'{where}.frequency_hz', spec.get('frequency_hz'), 1e-3, 100.0)
        elif 'frequency_hz' in spec:
            _fail(f'{where}.frequency_hz', 'is used by dynamic_input only')
        faults.append(FaultChoice(kind, _number(f'{where}.weight', spec.get('weight', 1.0), 0.0, 1e6),
                                  tuple(targets), magnitude, bool(spec.get('either_sign', False)), freq))
    if sum(f.weight for f in faults) <= 0.0:
        _fail(f'{name}: faults', 'every weight is 0')
    det = _keys(f'{name}: detectors', top.get('detectors') or {}, DETECTORS + ('arm_s',))

    def threshold(key: str, d: dict, default_th: Any, default_n: int, th_key: str = 'threshold',
                  n_key: str = 'debounce', hi: float = 1e9) -> ThresholdDetector:
        where = f'{name}: detectors.{key}'
        n = d.get(n_key, default_n)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
            _fail(f'{where}.{n_key}', f'{n!r} is not an integer in [1, 1000]')
        th = d.get(th_key, default_th)
        margin = _number(f'{where}.margin', d.get('margin', 0.0), 0.0, 10.0)
        if th == 'calibrate':
            return ThresholdDetector(None, n, margin)
        if isinstance(th, str):
            _fail(f'{where}.{th_key}', f"{th!r} is neither a number nor 'calibrate'")
        return ThresholdDetector(_number(f'{where}.{th_key}', th, 1e-9, hi), n, margin)

    residual = threshold('residual', _keys(f'{name}: detectors.residual', det.get('residual') or {},
                                           ('threshold', 'debounce', 'margin')), 0.5, 3)
    g_hat = threshold('g_hat', _keys(f'{name}: detectors.g_hat', det.get('g_hat') or {},
                                     ('threshold', 'debounce', 'margin')), 3.0, 3)
    tree_fields = [f.name for f in dataclasses.fields(TreeParams) if f.name != 'random_state']
    tree_in = _keys(f'{name}: detectors.tree', det.get('tree') or {}, tree_fields)
    tree_threshold = threshold('tree', tree_in, 0.5, 2, 'probability_threshold', 'debounce_frames',
                               hi=1.0 - 1e-9)
    tree_in['probability_threshold'] = tree_threshold.threshold or 0.5
    try:
        tree = TreeParams(**tree_in)
    except (TypeError, ValueError) as err:
        _fail(f'{name}: detectors.tree', str(err))
    return CampaignConfig(
        configuration=', '.join(confs), configurations=tuple(confs), envelope=envelope,
        sensor_draws=sensor_draws,
        fault_free_fraction=_number(f'{name}: fault_free_fraction', top.get('fault_free_fraction', 0.2), 0.0, 1.0),
        train_fraction=_number(f'{name}: train_fraction', top.get('train_fraction', 0.5), 0.0, 1.0),
        onset_s=_range(f'{name}: onset_s', top.get('onset_s', [3.0, 12.0]), 0.0, 600.0),
        min_fault_s=_number(f'{name}: min_fault_s', top.get('min_fault_s', 2.0), 0.0, 600.0),
        scenarios=tuple(scenarios), sensors=dict(sensors), faults=tuple(faults),
        residual=residual, g_hat=g_hat, tree=tree, tree_threshold=tree_threshold,
        arm_s=_number(f'{name}: detectors.arm_s', det.get('arm_s', 1.0), 0.0, 600.0), source=name)


# --- drawing the runs ------------------------------------------------------------------------

@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: base scenario, fault (None: fault-free), noise seed, split."""

    index: int
    scenario: str
    duration_s: float
    seed: int
    fault: Optional[FaultSpec]
    split: str                     # 'train' | 'test'
    configuration: str = 'passive_ftc'
    #: the drawn operating point (Envelope); None / 1.0: the base scenario's own
    speed_mps: Optional[float] = None
    mu: Optional[float] = None
    mass_scale: float = 1.0
    yaw_inertia_scale: float = 1.0
    #: the drawn sensor realism (SensorDraws): noise std scale, (channel bias, value) pairs
    noise_scale: float = 1.0
    sensor_biases: tuple[tuple[str, float], ...] = ()

    @property
    def onset_s(self) -> Optional[float]:
        return None if self.fault is None else self.fault.onset_s


def _scenario_durations(config: CampaignConfig, duration_s: Optional[float]) -> dict[str, float]:
    from vehicle_sim.scenario import load_scenario

    out = {}
    for name in config.scenarios:
        d = load_scenario(name).duration_s
        out[name] = d if duration_s is None else min(d, duration_s)
    return out


def draw_run(config: CampaignConfig, seed: int, index: int, durations: Mapping[str, float]) -> RunSpec:
    """Run ``index`` of a campaign seeded ``seed`` (its draws depend on (seed, index) only)."""
    rng = np.random.default_rng([seed, index])
    scenario = config.scenarios[int(rng.integers(len(config.scenarios)))]
    fault_free = bool(rng.random() < config.fault_free_fraction)
    weights = np.array([f.weight for f in config.faults])
    choice = config.faults[int(rng.choice(len(config.faults), p=weights / weights.sum()))]
    target = choice.targets[int(rng.integers(len(choice.targets)))]
    magnitude = float(rng.uniform(*choice.magnitude))
    if choice.either_sign and rng.random() < 0.5:
        magnitude = -magnitude
    frequency = float(rng.uniform(*choice.frequency_hz)) if choice.kind == 'dynamic_input' else 0.0
    duration = durations[scenario]
    lo, hi = config.onset_s
    hi = min(hi, duration - config.min_fault_s)
    if hi < lo:
        raise CampaignError(f'scenario {scenario} ({duration:g} s) leaves no onset in '
                            f'[{lo:g}, {config.onset_s[1]:g}] s with min_fault_s '
                            f'{config.min_fault_s:g} s; shorten the onset range or min_fault_s')
    onset = round(float(rng.uniform(lo, hi)), 3)
    noise_seed = int(rng.integers(2 ** 32))
    split = 'train' if rng.random() < config.train_fraction else 'test'
    fault = None if fault_free else FaultSpec(kind=choice.kind, target=target, magnitude=magnitude,
                                              onset_s=onset, frequency_hz=frequency)
    # drawn after everything above, and only when the file asks: a campaign file without
    # them draws exactly the runs it drew before they existed
    confs = config.configurations
    configuration = confs[int(rng.integers(len(confs)))] if len(confs) > 1 else confs[0]
    env = config.envelope

    def uniform(r: Optional[tuple[float, float]]) -> Optional[float]:
        return None if r is None else round(float(rng.uniform(*r)), 6)
    speed, mu = uniform(env.speed_mps), uniform(env.mu)
    mass, inertia = uniform(env.plant_mass_scale), uniform(env.plant_yaw_inertia_scale)
    draws = config.sensor_draws
    scale = uniform(draws.noise_scale)
    biases = tuple((k, uniform(r)) for k, r in draws.biases)
    return RunSpec(index, scenario, duration, noise_seed, fault, split, configuration, speed, mu,
                   1.0 if mass is None else mass, 1.0 if inertia is None else inertia,
                   1.0 if scale is None else scale, biases)


def draw_runs(config: CampaignConfig, runs: int, seed: int,
              duration_s: Optional[float] = None) -> list[RunSpec]:
    """The ``runs`` runs of a campaign (``duration_s`` cuts longer scenarios)."""
    durations = _scenario_durations(config, duration_s)
    return [draw_run(config, seed, i, durations) for i in range(runs)]


# --- one run ---------------------------------------------------------------------------------

_PARAMS_CACHE: dict[tuple[str, str], dict] = {}


_SCENARIO_CACHE: dict[str, Any] = {}


def _base_scenario(name: str):
    """A base scenario, parsed once per process (every run of a campaign starts from one)."""
    from vehicle_sim.scenario import load_scenario

    if name not in _SCENARIO_CACHE:
        _SCENARIO_CACHE[name] = load_scenario(name)
    return _SCENARIO_CACHE[name]


def run_scenario(spec: RunSpec, config: CampaignConfig):
    """The scenario run ``spec`` drives: its base scenario with the drawn fault, the
    campaign's sensor noise, the run's noise seed and its operating point (:class:`Envelope`)."""
    from ftc_common.vehicle import vehicle_params
    from vehicle_sim.scenario import FrozenDict, at_speed

    base = _base_scenario(spec.scenario)
    if spec.speed_mps is not None:
        base = at_speed(base, spec.speed_mps)
    plant = dict(base.plant_overrides)
    if spec.mass_scale != 1.0 or spec.yaw_inertia_scale != 1.0:
        nominal = vehicle_params(base.vehicle, base.plant_vehicle_overrides)
        plant.update(m=spec.mass_scale * nominal.m, Iz=spec.yaw_inertia_scale * nominal.Iz)
    return dataclasses.replace(
        base, name=f'{base.name}-campaign-{spec.index}', duration_s=spec.duration_s,
        faults=() if spec.fault is None else (spec.fault,),
        sensor_overrides=FrozenDict(run_sensors(spec, config)), seed=spec.seed,
        mu=base.mu if spec.mu is None else spec.mu, plant_overrides=FrozenDict(plant))


def run_sensors(spec: RunSpec, config: CampaignConfig) -> dict[str, float]:
    """The sensor settings of run ``spec``: the campaign's, every noise std times the drawn
    scale, the drawn biases in place of the campaign's (:class:`SensorDraws`)."""
    sensors = dict(config.sensors)
    if spec.noise_scale != 1.0:
        sensors = {k: v * spec.noise_scale if k.endswith('_std') else v for k, v in sensors.items()}
    sensors.update(spec.sensor_biases)
    return sensors


_PATH_CACHE: dict[str, tuple[Any, np.ndarray, np.ndarray]] = {}


def _base_path(name: str) -> tuple[Any, np.ndarray, np.ndarray]:
    """A base scenario's path, its knots' s and |curvature|, built once per process."""
    if name not in _PATH_CACHE:
        path = _base_scenario(name).make_path()
        knots = path.knots()
        _PATH_CACHE[name] = path, knots.s, np.abs(knots.curvature)
    return _PATH_CACHE[name]


def physical_demand(spec: RunSpec, config: CampaignConfig) -> dict[str, Any]:
    """What run ``spec``'s reference asks of the road (docs/equations.md 2.8): the peak lateral
    acceleration v^2 max|rho| over the part of the path the run drives (s <= v T; a lengthened
    path adds straight or the same circle, so the base path's curvature tells), the road's
    mu g, their ratio, and ``feasible`` (ratio <= the envelope's ``feasible_demand``)."""
    from ftc_common.vehicle import G_ACC

    base = _base_scenario(spec.scenario)
    _, s, abs_curvature = _base_path(spec.scenario)
    speed = base.speed if spec.speed_mps is None else spec.speed_mps
    mu = base.mu if spec.mu is None else spec.mu
    # curvature is linear between knots: its peak over the drive is at a knot
    peak = speed ** 2 * float(np.max(abs_curvature[s <= speed * spec.duration_s + 1e-9]))
    ratio = peak / (mu * G_ACC)
    return {'speed_mps': speed, 'mu': mu, 'peak_lat_acc_mps2': peak, 'demand_mu_g': ratio,
            'feasible': bool(ratio <= config.envelope.feasible_demand)}


def run_spec(spec: RunSpec, config: CampaignConfig) -> dict[str, Any]:
    """
    Drive one run headlessly and keep what the detectors see.

    Returns the run's ``abs_residual`` |e| (sensed) and ``g_hat_norm`` per control period,
    ``features`` (frames x FEATURES) and ``frame_t``, and its outcome: ``max_abs_e_m``
    (true lateral offset), ``left_lane`` and ``left_lane_time_s`` (the run metrics' rule,
    :func:`ftc_tools.metrics.lane_departure`: |e| beyond (lane - vehicle width)/2, or the
    body outside a cone lane on a track that has them), ``period``, ``wall_s`` (the headless
    run with its set-up) and ``loop_s`` (its period loop alone).
    """
    from ftc_common.paths import cone_lanes
    from ftc_common.vehicle import vehicle_params
    from ftc_tools.headless import node_params, run_headless
    from ftc_tools.metrics import lane_departure, lane_margin

    scenario = run_scenario(spec, config)
    # node parameters do not depend on faults, noise, seed or the plant-only changes
    key = (spec.scenario, spec.configuration, scenario.speed, scenario.mu)
    params = _PARAMS_CACHE.get(key)
    if params is None:
        params = node_params(scenario, spec.configuration)
        if spec.speed_mps is None and spec.mu is None:   # drawn points would only fill memory
            _PARAMS_CACHE[key] = params
    start = time.perf_counter()
    run = run_headless(scenario, spec.configuration, record=False, params=params)
    wall = time.perf_counter() - start
    if run.stage_exceptions:   # a hold that hid an exception is a crash, not a success
        raise StageException(run.stage_exceptions)
    period = scenario.control_period_s
    stride = frame_stride(period)
    # a configuration without the observer or the fault estimator (nominal) estimates
    # nothing: the detectors read 0 there (||g_hat|| never alarms), not NaN
    g_hat, output_error = (np.zeros_like(a) if np.isnan(a).all() else a
                           for a in (run.g_hat, run.output_error))
    g_norm = np.linalg.norm(g_hat, axis=1)
    vehicle = vehicle_params(scenario.vehicle, scenario.vehicle_overrides)
    feats = run_frame_features(run, params)
    width = float(vehicle.width)
    left_time, _ = lane_departure(run.t, run.lateral_offset,
                                  lane_margin(scenario.lane_width_m, width), run.x, run.y,
                                  cone_lanes(_base_path(spec.scenario)[0]), width)
    max_e = float(np.max(np.abs(run.lateral_offset)))
    return {'index': spec.index, 'abs_residual': np.abs(run.sensed_lateral_offset),
            'g_hat_norm': g_norm, 'features': feats, 'frame_t': run.t[::stride],
            'max_abs_e_m': max_e, 'left_lane': left_time is not None,
            'left_lane_time_s': left_time, 'period': period, 'wall_s': wall,
            'loop_s': run.wall_time_s,
            'observable_s': observable_time(spec, run, scenario, stride),
            # NaN: the configuration has no monitor; inf: its monitor did not alarm
            'monitor_alarm_s': (math.nan if np.isnan(run.alarm).all() else
                                math.inf if run.alarm_time_s is None else float(run.alarm_time_s))}


#: the learned detector's node (its actuator model step is the features')
LEARNED_MONITOR_NODE = 'learned_monitor'
#: fault target -> the sensor noise std (SensorConfig key) its actuator output is judged by
_MATCHING_SENSOR = {'front_steer': 'steer_angle_noise_std', 'body': 'yaw_rate_noise_std',
                    **{w: 'motor_torque_noise_std' for w in WHEELS}}


def observable_time(spec: RunSpec, run: Any, scenario: Any, stride: int) -> Optional[float]:
    """
    When run ``spec``'s fault became observable (docs/equations.md 3.7;
    :func:`fault_monitor.detection.observable_since` on the frames), NaN for a rear-steer
    fault (not assessed: scored from its onset) and for a fault-free run, None if never.

    The deviation judged: the true front road-wheel angle, or the faulty motor's delivered
    torque, minus the healthy twin's (:class:`ftc_common.actuator_model.ActuatorModel` of the plant's vehicle,
    fed with the run's commands), against the steering-angle or motor-torque sensor's noise;
    for a dynamic_input disturbance, its yaw moment against the yaw moment that changes the
    yaw rate by one gyro noise std in one control period (sigma_r Iz / T, the plant's Iz).
    """
    from ftc_common.vehicle import vehicle_params
    from ftc_common.actuator_model import ActuatorModel

    fault = spec.fault
    if fault is None or fault.target not in _MATCHING_SENSOR:
        return math.nan
    sigma = float(getattr(scenario.sensors, _MATCHING_SENSOR[fault.target]))  # the run's own
    plant = vehicle_params(scenario.vehicle, scenario.plant_vehicle_overrides)
    if fault.target == 'body':
        deviation = run.fault_yaw_moment
        sigma *= plant.Iz / scenario.control_period_s
    else:
        twin = ActuatorModel(plant, scenario.plant_dt_s, scenario.substeps)
        front, torque = twin.response(run.front_steer_cmd[:-1], run.wheel_torque_cmd[:-1])
        if fault.target == 'front_steer':
            deviation = run.front_steer_angle - front
        else:
            i = WHEELS.index(fault.target)
            deviation = run.applied_torque[:, i] - torque[:, i]
    return detection.observable_since(run.t[::stride], deviation[::stride], sigma)


def run_frame_features(run: Any, params: Mapping[str, Mapping[str, Any]]) -> np.ndarray:
    """The frame features (:data:`fault_monitor.features.FEATURES`) of a headless run as the
    learned detector's node computes them online: the series the stages saw, the vehicle of the
    controllers, the node's actuator-model step (the scenario's plant step without the node)."""
    from ftc_common.vehicle import vehicle_params

    scenario = run.scenario
    period = scenario.control_period_s
    # a configuration without the observer or the fault estimator (nominal) estimates
    # nothing: the features read 0 there, not NaN
    g_hat, output_error = (np.zeros_like(a) if np.isnan(a).all() else a
                           for a in (run.g_hat, run.output_error))
    return frame_features({
        'lateral_offset': run.sensed_lateral_offset, 'heading_error': run.sensed_heading_error,
        'g_hat': g_hat, 'yaw_rate': run.sensed_yaw_rate, 'speed': run.sensed_speed,
        'curvature': run.sensed_curvature, 'output_error': output_error,
        'position': run.sensed_position, 'front_steer_measured': run.sensed_front_steer,
        'front_steer_command': run.front_steer_cmd, 'wheel_torque_applied': run.reported_torque,
        'wheel_torque_command': run.wheel_torque_cmd}, period, frame_stride(period),
        vehicle_params(scenario.vehicle, scenario.vehicle_overrides),
        params[LEARNED_MONITOR_NODE]['actuator_model_dt'] if LEARNED_MONITOR_NODE in params
        else scenario.plant_dt_s)


class StageException(RuntimeError):
    """A run whose stage(s) held their output on an exception of their step (the headless
    runner survives it as the nodes do; the run counts as crashed): ``records`` is
    HeadlessRun.stage_exceptions, ``stage_traceback`` the first stage's first traceback."""

    def __init__(self, records: Mapping[str, Mapping[str, Any]]) -> None:
        self.records = dict(records)
        parts = [f"{name} x{r['count']} ({next(iter(r['messages']), '')})"
                 for name, r in self.records.items()]
        super().__init__('stage exception(s), output held: ' + '; '.join(parts))
        self.stage_traceback = ''.join(
            f"--- {name}: first of {r['count']} exception(s) ---\n{r['traceback']}"
            for name, r in self.records.items())


def crash_record(spec: RunSpec, error: BaseException, wall_s: float = 0.0) -> dict[str, Any]:
    """What a run that raised leaves: its index, the error line and the traceback text (for
    a :class:`StageException`, the stage's own traceback follows)."""
    return {'index': spec.index, 'crashed': True, 'error': f'{type(error).__name__}: {error}',
            'traceback': ''.join(traceback.format_exception(type(error), error,
                                                            error.__traceback__))
            + getattr(error, 'stage_traceback', ''),
            'wall_s': wall_s}


def is_crashed(result: Mapping[str, Any]) -> bool:
    """True for a :func:`crash_record`."""
    return bool(result.get('crashed', False))


def run_or_crash(spec: RunSpec, config: CampaignConfig) -> dict[str, Any]:
    """
    :func:`run_spec`, or its :func:`crash_record` if it raises: one run's failure (e.g. a
    controller dividing by zero) is that run's outcome, not the campaign's. Only Exception is
    caught; KeyboardInterrupt and SystemExit still stop the campaign (Ctrl-C).
    """
    start = time.perf_counter()
    try:
        return run_spec(spec, config)
    except Exception as err:    # noqa: BLE001 - recorded with its traceback
        return crash_record(spec, err, time.perf_counter() - start)


# --- the data of a campaign ------------------------------------------------------------------

@dataclass
class CampaignData:
    """
    The runs of a campaign and what the detectors see of each: ``results`` holds one entry
    per finished run, :func:`run_spec`'s or a :func:`crash_record` (``crashed``).
    """

    specs: list[RunSpec]
    results: list[dict[str, Any]]
    seed: int
    requested_runs: int

    @property
    def complete(self) -> bool:
        """Every requested run finished (crashed runs included: they were not interrupted)."""
        return len(self.results) == self.requested_runs

    @property
    def scored_results(self) -> list[dict[str, Any]]:
        """The results of the runs that did not crash (what the detectors see)."""
        return [r for r in self.results if not is_crashed(r)]

    @property
    def crashed(self) -> list[dict[str, Any]]:
        """The crash records, in run order."""
        return [r for r in self.results if is_crashed(r)]

    def save(self, path: Path) -> None:
        """``series.npz``: ragged series concatenated, with offsets per run (crashed runs have
        none and are not in it)."""
        results = self.scored_results

        def cat(key: str) -> tuple[np.ndarray, np.ndarray]:
            parts = [r[key] for r in results]
            offsets = np.cumsum([0] + [len(p) for p in parts])
            return (np.concatenate(parts) if parts else np.zeros(0)), offsets
        arrays = {}
        for key in ('abs_residual', 'g_hat_norm', 'features', 'frame_t'):
            arrays[key], arrays[key + '_offsets'] = cat(key)
        arrays['index'] = np.array([r['index'] for r in results], dtype=np.int64)
        arrays['period'] = np.array([r['period'] for r in results])
        # observable time [s]; NaN: not assessed (fault-free, rear steer); inf: never observable
        arrays['observable_s'] = np.array([math.inf if r.get('observable_s', math.nan) is None
                                           else r.get('observable_s', math.nan) for r in results])
        arrays['monitor_alarm_s'] = np.array([r.get('monitor_alarm_s', math.nan) for r in results])
        arrays['feature_names'] = np.array(FEATURES)
        np.savez_compressed(path, **arrays)


def load_series(path: Path) -> dict[int, dict[str, np.ndarray]]:
    """Run index -> its series from a ``series.npz`` (inverse of :meth:`CampaignData.save`)."""
    keys = ('abs_residual', 'g_hat_norm', 'features', 'frame_t')
    with np.load(path) as z:     # each z[...] decompresses the whole array: read each once
        names = tuple(str(f) for f in z['feature_names']) if 'feature_names' in z.files else ()
        if names != FEATURES:
            raise CampaignError(f'{path}: its frame features ({len(names)}) are not this '
                                f"version's ({len(FEATURES)}, fault_monitor.features.FEATURES); "
                                're-run the campaign')
        arrays = {k: z[k] for k in keys + tuple(k + '_offsets' for k in keys) + ('index', 'period')}
        observable = z['observable_s'] if 'observable_s' in z.files else None
        monitor = z['monitor_alarm_s'] if 'monitor_alarm_s' in z.files else None
    out = {}
    for j, index in enumerate(arrays['index']):
        run: dict[str, Any] = {'period': float(arrays['period'][j])}
        if observable is not None:
            value = float(observable[j])
            run['observable_s'] = None if math.isinf(value) else value
        if monitor is not None:
            run['monitor_alarm_s'] = float(monitor[j])
        for key in keys:
            a, b = arrays[key + '_offsets'][j], arrays[key + '_offsets'][j + 1]
            run[key] = arrays[key][a:b]
        out[int(index)] = run
    return out


# --- scoring ---------------------------------------------------------------------------------

@dataclass
class Scored:
    """
    Per detector: the outcome and frame counts of each run (in ``runs`` order), and the
    thresholds used (calibrated ones resolved).
    """

    runs: list[int]
    outcomes: dict[str, list[detection.RunOutcome]]
    counts: dict[str, list[detection.FrameCounts]]
    tree: Optional[TreeDetector]
    thresholds: dict[str, float]
    notes: list[str]
    #: per run: when its fault became observable [s] (:func:`observable_time`; None: never;
    #: a fault that was not assessed counts from its onset; fault-free runs: None)
    observable: list[Optional[float]] = dataclasses.field(default_factory=list)
    #: the isolation tree (trained with the detector tree) and, per run the tree detected,
    #: what it isolated (run index -> Isolation; None: the run ended before it decided)
    isolation_tree: Optional[IsolationTree] = None
    isolation: dict[int, Optional[Isolation]] = dataclasses.field(default_factory=dict)

    def only(self, specs: Sequence[RunSpec], split: str) -> 'Scored':
        """The same scores restricted to the runs of one split (same tree and thresholds)."""
        keep = {s.index for s in specs if s.split == split}
        pos = [j for j, index in enumerate(self.runs) if index in keep]
        return Scored([self.runs[j] for j in pos],
                      {n: [o[j] for j in pos] for n, o in self.outcomes.items()},
                      {n: [c[j] for j in pos] for n, c in self.counts.items()},
                      self.tree, self.thresholds, self.notes,
                      [self.observable[j] for j in pos] if self.observable else [],
                      self.isolation_tree, {i: v for i, v in self.isolation.items() if i in keep})


def _armed(values: np.ndarray, times: np.ndarray, arm_s: float) -> np.ndarray:
    """The series with the samples before ``arm_s`` blanked (NaN: the rule skips them)."""
    out = np.array(values, dtype=float)
    out[times < arm_s - 1e-9] = np.nan
    return out


def _sample_times(run: Mapping[str, Any]) -> np.ndarray:
    return np.arange(len(run['abs_residual'])) * run['period']


def _healthy(values: np.ndarray, times: np.ndarray, spec: RunSpec) -> np.ndarray:
    """The samples of a run before its fault (all of a fault-free run)."""
    return values if spec.onset_s is None else values[times < spec.onset_s - 1e-9]


def _frame_decisions(frame_t: np.ndarray, alarm_s: Optional[float]) -> np.ndarray:
    return np.zeros(frame_t.size, bool) if alarm_s is None else frame_t >= alarm_s - 1e-9


def _train_runs(specs: Sequence[RunSpec], series: Mapping[int, Any]) -> list[RunSpec]:
    return [s for s in specs if s.split == 'train' and s.index in series]


def _training_frames(spec: RunSpec, run: Mapping[str, Any], arm_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(frames kept, their labels) of one training run: the armed frames before its fault
    (healthy), and those from the time its fault became observable on (faulty); the frames
    between the onset and observability, and every faulty frame of a fault that never became
    observable, are left out: they look healthy because nothing of the fault shows yet, and
    labelled faulty they would teach the tree to flag healthy-looking frames."""
    t = run['frame_t']
    armed = t >= arm_s - 1e-9
    if spec.fault is None:
        return armed, np.zeros(t.shape, bool)
    since = _observable(spec, run)
    healthy = t < spec.onset_s - 1e-9
    faulty = np.zeros(t.shape, bool) if since is None else t >= since - 1e-9
    return armed & (healthy | faulty), faulty


def train_tree(specs: Sequence[RunSpec], series: Mapping[int, Mapping[str, np.ndarray]],
               params: TreeParams, seed: int, arm_s: float = 0.0) -> TreeDetector:
    """The tree trained on the armed frames of the 'train' runs, healthy before the onset and
    faulty from observability (:func:`_training_frames`; CampaignError if it cannot be)."""
    train = _train_runs(specs, series)
    if not train:
        raise CampaignError('no run in the training split; use more runs or a larger train_fraction')
    kept = [_training_frames(s, series[s.index], arm_s) for s in train]
    X = np.concatenate([series[s.index]['features'][k] for s, (k, _) in zip(train, kept)])
    y = np.concatenate([labels[k] for k, labels in kept])
    if y.all() or not y.any():
        raise CampaignError('the training split has frames of one class only (all faulty or all '
                            'healthy); use more runs')
    return TreeDetector(dataclasses.replace(params, random_state=int(seed) % 2 ** 32),
                        FEATURES, use=DETECTION_FEATURES).fit(X, y)


def train_isolation(specs: Sequence[RunSpec], series: Mapping[int, Mapping[str, np.ndarray]],
                    seed: int, arm_s: float = 0.0) -> IsolationTree:
    """The isolation tree (:class:`fault_monitor.isolation.IsolationTree`) on the faulty,
    armed frames of the faulty 'train' runs from the time their fault became observable
    (from the onset where not assessed; an unobservable run adds none), each labelled
    ``<target>/<kind>``; CampaignError if there are none."""
    X, y = [], []
    for s in _train_runs(specs, series):
        run = series[s.index]
        since = _observable(s, run)
        if since is None:
            continue
        keep = (run['frame_t'] >= since - 1e-9) & (run['frame_t'] >= arm_s - 1e-9)
        if keep.any():
            X.append(run['features'][keep])
            y += [class_label(s.fault.target, s.fault.kind)] * int(keep.sum())
    if not y:
        raise CampaignError('no observable faulty frame in the training split to isolate from')
    return IsolationTree.fit(np.concatenate(X), y, FEATURES, random_state=int(seed) % 2 ** 32)


def isolation_summary(specs: Sequence[RunSpec], scored: Scored) -> dict[str, Any]:
    """How the isolation did on the runs the tree detected: decided runs, the failed actuator
    and the fault kind right [%], and the confusion counts true actuator -> isolated actuator
    ('undecided': the run ended before the vote)."""
    spec_of = {s.index: s for s in specs}
    confusion: dict[str, dict[str, int]] = {}
    right_actuator = right_kind = decided = 0
    for index, iso in sorted(scored.isolation.items()):
        fault = spec_of[index].fault
        row = confusion.setdefault(fault.target, {})
        name = 'undecided' if iso is None else iso.actuator
        row[name] = row.get(name, 0) + 1
        if iso is not None:
            decided += 1
            right_actuator += iso.actuator == fault.target
            right_kind += iso.actuator == fault.target and iso.kind == fault.kind
    n = len(scored.isolation)
    return {'detected_runs': n, 'decided_runs': decided,
            'actuator_accuracy_pct': 100.0 * right_actuator / n if n else None,
            'kind_accuracy_pct': 100.0 * right_kind / n if n else None,
            'frames': None if scored.isolation_tree is None else scored.isolation_tree.frames,
            'confusion': {k: dict(sorted(v.items())) for k, v in sorted(confusion.items())}}


def _tree_flags(tree: TreeDetector, run: Mapping[str, Any], threshold: float, arm_s: float) -> np.ndarray:
    flags = tree.classify(run['features'], threshold)
    flags[run['frame_t'] < arm_s - 1e-9] = False
    return flags


def resolve_thresholds(specs: Sequence[RunSpec], series: Mapping[int, Mapping[str, Any]],
                       config: CampaignConfig, tree: Optional[TreeDetector],
                       residual: ThresholdDetector, g_hat: ThresholdDetector,
                       tree_threshold: ThresholdDetector) -> tuple[dict[str, float], list[str]]:
    """Each detector's threshold: as given, or calibrated on the healthy (pre-onset, armed)
    samples of the training runs so that none of them would alarm."""
    train = _train_runs(specs, series)
    out: dict[str, float] = {}
    notes: list[str] = []
    for name, det, key in (('residual', residual, 'abs_residual'), ('g_hat', g_hat, 'g_hat_norm')):
        if det.threshold is not None:
            out[name] = det.threshold
            continue
        healthy = []
        for s in train:
            run = series[s.index]
            t = _sample_times(run)
            healthy.append(_healthy(_armed(run[key], t, config.arm_s), t, s))
        out[name] = detection.calibrated_threshold(healthy, det.debounce, det.margin)
    if tree is not None:
        if tree_threshold.threshold is not None:
            out['tree'] = tree_threshold.threshold
        else:
            healthy = []
            for s in train:
                run = series[s.index]
                p = tree.probability(run['features'])
                p[run['frame_t'] < config.arm_s - 1e-9] = np.nan
                healthy.append(_healthy(p, run['frame_t'], s))
            out['tree'] = detection.calibrated_threshold(healthy, tree_threshold.debounce,
                                                         tree_threshold.margin)
            if out['tree'] >= 1.0:
                notes.append('tree: healthy training frames reach P(faulty) = 1 on '
                             f'{tree_threshold.debounce} frames in a row; no probability '
                             'threshold is free of false alarms, the tree never alarms')
    for name, value in out.items():
        if not math.isfinite(value):
            notes.append(f'{name}: no healthy training sample to calibrate on; threshold 0')
            out[name] = 0.0
    return out, notes


def score(specs: Sequence[RunSpec], series: Mapping[int, Mapping[str, np.ndarray]],
          config: CampaignConfig, seed: int, *,
          residual: Optional[ThresholdDetector] = None, g_hat: Optional[ThresholdDetector] = None,
          tree: Optional[TreeDetector] = None, tree_threshold: Optional[ThresholdDetector] = None,
          splits: Sequence[str] = ('train', 'test'), isolate: bool = True) -> Scored:
    """
    Every detector on the runs of ``splits`` (default: all; the summary uses 'test' only).

    ``residual``/``g_hat``/``tree_threshold`` default to the campaign's (calibrated ones are
    calibrated on the 'train' runs); ``tree`` is trained here unless given (None if it cannot
    be, with the reason in ``notes``), and with it the isolation tree unless ``isolate`` is
    False (threshold sweeps). Samples before ``config.arm_s`` are not judged.
    """
    residual = residual or config.residual
    g_hat = g_hat or config.g_hat
    tree_threshold = tree_threshold or config.tree_threshold
    notes = []
    if tree is None:
        try:
            tree = train_tree(specs, series, config.tree, seed, config.arm_s)
        except CampaignError as err:
            notes.append(f'tree not trained: {err}')
    thresholds, more = resolve_thresholds(specs, series, config, tree, residual, g_hat, tree_threshold)
    notes += more
    isolation_tree = None
    if tree is not None and isolate:
        try:
            isolation_tree = train_isolation(specs, series, seed, config.arm_s)
        except CampaignError as err:
            notes.append(f'isolation tree not trained: {err}')
    isolated: dict[int, Optional[Isolation]] = {}
    chosen = [s for s in specs if s.split in splits and s.index in series]
    observable = [_observable(s, series[s.index]) for s in chosen]
    outcomes: dict[str, list] = {d: [] for d in DETECTORS}
    counts: dict[str, list] = {d: [] for d in DETECTORS}
    for s in chosen:
        run = series[s.index]
        labels = frame_labels(run['frame_t'], s.onset_s)
        t = _sample_times(run)
        for name, key, det in (('residual', 'abs_residual', residual), ('g_hat', 'g_hat_norm', g_hat)):
            start = time.perf_counter()
            k = detection.first_alarm_index(_armed(run[key], t, config.arm_s), thresholds[name],
                                            det.debounce)
            cost = time.perf_counter() - start
            alarm = None if k is None else float(t[k])
            outcomes[name].append(detection.RunOutcome(alarm, s.onset_s))
            counts[name].append(detection.frame_counts(labels, _frame_decisions(run['frame_t'], alarm), cost))
        if tree is not None:
            start = time.perf_counter()
            flags = _tree_flags(tree, run, thresholds['tree'], config.arm_s)
            j = detection.first_alarm_index(flags.astype(float), 0.5, tree_threshold.debounce)
            cost = time.perf_counter() - start
            alarm = None if j is None else float(run['frame_t'][j])
            outcomes['tree'].append(detection.RunOutcome(alarm, s.onset_s))
            if isolation_tree is not None and outcomes['tree'][-1].detected:
                isolated[s.index] = isolate_run(isolation_tree, run['features'], j)
            counts['tree'].append(detection.frame_counts(labels, _frame_decisions(run['frame_t'], alarm), cost))
        online = run.get('monitor_alarm_s', math.nan)
        if not math.isnan(online):
            alarm = None if math.isinf(online) else online
            outcomes.setdefault(ONLINE, []).append(detection.RunOutcome(alarm, s.onset_s))
            counts.setdefault(ONLINE, []).append(
                detection.frame_counts(labels, _frame_decisions(run['frame_t'], alarm)))
    if tree is None:
        del outcomes['tree'], counts['tree']
    if ONLINE in outcomes and len(outcomes[ONLINE]) != len(chosen):
        # a campaign mixing loops with and without a monitor: the online figures would cover
        # only some runs, so they are left out
        del outcomes[ONLINE], counts[ONLINE]
        notes.append('online: not every scored run has a monitor in its loop; not scored')
    return Scored([s.index for s in chosen], outcomes, counts, tree, thresholds, notes, observable,
                  isolation_tree, isolated)


def _observable(spec: RunSpec, run: Mapping[str, Any]) -> Optional[float]:
    """When the run's fault became observable (None: never or fault-free); a fault that was
    not assessed (NaN: rear steer, or a campaign written before this existed) from its onset."""
    if spec.fault is None:
        return None
    value = run.get('observable_s', math.nan)
    return spec.onset_s if value is not None and math.isnan(value) else value


def summaries(scored: Scored) -> dict[str, detection.DetectorSummary]:
    observable = scored.observable if len(scored.observable) == len(scored.runs) else None
    return {name: detection.summarise(scored.counts[name], scored.outcomes[name], observable)
            for name in scored.outcomes}


def by_kind(specs: Sequence[RunSpec], scored: Scored) -> dict[str, dict[str, float]]:
    """Run detection rate [%] per fault kind and detector (held-out runs scored)."""
    kind_of = {s.index: (s.fault.kind if s.fault else None) for s in specs}
    out: dict[str, dict[str, float]] = {}
    for name, outs in scored.outcomes.items():
        per: dict[str, list[bool]] = {}
        for index, o in zip(scored.runs, outs):
            if kind_of[index] is not None:
                per.setdefault(kind_of[index], []).append(o.detected)
        out[name] = {k: 100.0 * sum(v) / len(v) for k, v in sorted(per.items())}
    return out


def _not_assessed(run: Mapping[str, Any]) -> bool:
    value = run.get('observable_s', math.nan)
    return value is not None and math.isnan(value)


def observability_summary(specs: Sequence[RunSpec], scored: Scored) -> dict[str, Any]:
    """Faulty runs (both splits) whose fault never became observable (:func:`observable_time`):
    their number and share overall [%], the unobservable share per fault kind [%], and the
    faulty runs not assessed (scored from their onset)."""
    spec_of = {s.index: s for s in specs}
    faulty = [(spec_of[i].fault.kind, t) for i, t in zip(scored.runs, scored.observable)
              if spec_of[i].fault is not None]
    per: dict[str, list[bool]] = {}
    for kind, t in faulty:
        per.setdefault(kind, []).append(t is None)
    never = sum(t is None for _, t in faulty)
    # faults on an actuator without a matching sensor (rear steer) are scored from the onset
    unassessed = sum(1 for i in scored.runs if spec_of[i].fault is not None
                     and spec_of[i].fault.target not in _MATCHING_SENSOR)
    return {'faulty_runs': len(faulty), 'unobservable_runs': never, 'not_assessed_runs': unassessed,
            'unobservable_pct': 100.0 * never / len(faulty) if faulty else None,
            'unobservable_by_kind_pct': {k: 100.0 * sum(v) / len(v) for k, v in sorted(per.items())}}


# --- running ---------------------------------------------------------------------------------

class RunProgress(ProgressLine):
    """``campaign: 123/1000 runs [#####   ] 4.2 runs/s, ETA 3m29s`` (ProgressLine)."""

    def __init__(self, total: int, label: str = 'campaign', stream=None) -> None:
        super().__init__(stream)
        self.total, self.label = total, label

    def update(self, done: int) -> None:  # type: ignore[override]
        wall = self.elapsed
        rate = done / wall if wall > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float('nan')
        eta_text = f'{int(eta // 60)}m{int(eta % 60):02d}s' if math.isfinite(eta) else '?'
        super().update(done / self.total if self.total else 1.0,
                       f'{self.label}: {done}/{self.total} runs', f'{rate:.2f} runs/s, ETA {eta_text}')


_WORKER_CONFIG: Optional[CampaignConfig] = None


def _single_threaded_blas() -> None:
    """One BLAS thread per process: the loop's linear algebra is tiny, and OpenBLAS threads of
    two workers fighting over two cores made scipy's expm 25-100x slower (measured)."""
    from threadpoolctl import threadpool_limits
    threadpool_limits(1)


def _init_worker(config: CampaignConfig) -> None:
    global _WORKER_CONFIG
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _single_threaded_blas()
    _WORKER_CONFIG = config


def _worker_run(spec: RunSpec) -> dict[str, Any]:
    assert _WORKER_CONFIG is not None
    return run_or_crash(spec, _WORKER_CONFIG)     # a raising run returns its crash record


#: where the runs go: local processes, or a Dask cluster (ftc_tools.dask_backend)
BACKENDS = ('local', 'dask')


def execute(specs: Sequence[RunSpec], config: CampaignConfig, workers: int = 1,
            on_result: Optional[Callable[[int], None]] = None, backend: str = 'local',
            address: Optional[str] = None) -> tuple[list[dict], bool]:
    """
    Run ``specs`` over ``workers`` processes (1: in this process), or on a Dask cluster
    (``backend='dask'``: the one at ``address``, or a local one of ``workers`` processes).
    Returns (results in spec order, interrupted): on Ctrl-C the finished runs are returned
    with interrupted = True. A run that raises gives its :func:`crash_record` and the others go on.
    """
    if backend not in BACKENDS:
        raise CampaignError(f'--backend {backend!r} is not allowed; allowed: {", ".join(BACKENDS)}')
    if backend == 'dask':
        from ftc_tools.dask_backend import execute_dask
        try:
            results, interrupted = execute_dask(specs, config, workers, address, on_result)
        except (ValueError, OSError, TimeoutError) as err:
            raise CampaignError(f'dask backend: {err}') from None
        return [results[s.index] for s in specs if s.index in results], interrupted
    results: dict[int, dict] = {}
    interrupted = False
    try:
        if workers <= 1:
            _single_threaded_blas()
            for spec in specs:
                results[spec.index] = run_or_crash(spec, config)
                if on_result:
                    on_result(len(results))
        else:
            ctx = multiprocessing.get_context('fork')
            pool = ctx.Pool(workers, initializer=_init_worker, initargs=(config,))
            try:
                for result in pool.imap_unordered(_worker_run, specs, chunksize=1):
                    results[result['index']] = result
                    if on_result:
                        on_result(len(results))
                pool.close()
            finally:
                pool.terminate()
                pool.join()
    except KeyboardInterrupt:
        interrupted = True
    return [results[s.index] for s in specs if s.index in results], interrupted


# --- writing ---------------------------------------------------------------------------------

def _fmt(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)   # shortest text that reads back to the same float
    return str(value)


RUN_COLUMNS = ('run', 'split', 'scenario', 'duration_s', 'fault_kind', 'fault_target',
               'magnitude', 'frequency_hz', 'onset_s', 'noise_seed', 'configuration',
               'speed_mps', 'mu', 'mass_scale', 'yaw_inertia_scale', 'peak_lat_acc_mps2',
               'demand_mu_g', 'feasible', 'max_abs_e_m', 'left_lane', 'crashed', 'observable_s')
#: Directory of a campaign directory with the traceback of each crashed run.
CRASH_DIR = 'crashes'


def crash_file(index: int) -> str:
    """Path of run ``index``'s traceback, relative to the campaign directory."""
    return f'{CRASH_DIR}/run-{index}.txt'


def run_rows(data: CampaignData, scored: Scored, config: CampaignConfig) -> list[dict[str, str]]:
    """runs.csv rows: the draw, the outcome, and per detector alarm/delay/false alarm/frames
    (a crashed run: ``crashed`` true, the outcome and detector columns empty)."""
    result_of = {r['index']: r for r in data.results}
    position = {index: j for j, index in enumerate(scored.runs)}
    rows = []
    for s in data.specs:
        if s.index not in result_of:
            continue
        r = result_of[s.index]
        f = s.fault
        j_obs = position.get(s.index) if scored.observable else None
        row = {'run': s.index, 'split': s.split, 'scenario': s.scenario, 'duration_s': s.duration_s,
               'fault_kind': f.kind if f else 'none', 'fault_target': f.target if f else '',
               'magnitude': f.magnitude if f else None, 'frequency_hz': f.frequency_hz if f else None,
               'onset_s': s.onset_s, 'noise_seed': s.seed, 'configuration': s.configuration,
               **physical_demand(s, config), 'mass_scale': s.mass_scale,
               'yaw_inertia_scale': s.yaw_inertia_scale, 'max_abs_e_m': r.get('max_abs_e_m'),
               'left_lane': r.get('left_lane'), 'crashed': is_crashed(r),
               # when the fault became observable [s]; 'never'; 'n/a': not assessed (rear steer,
               # scored from its onset); empty: fault-free or not scored
               'observable_s': (None if f is None or j_obs is None else
                                'n/a' if _not_assessed(r) else
                                'never' if scored.observable[j_obs] is None else scored.observable[j_obs])}
        if config.sensor_draws.drawn:     # columns of their own only where drawn
            row.update({'noise_scale': s.noise_scale, **dict(s.sensor_biases)})
        if scored.isolation_tree is not None:   # what the tree's isolation named, if it ran
            iso = scored.isolation.get(s.index)
            row.update({'isolated_actuator': '' if iso is None else iso.actuator,
                        'isolated_kind': '' if iso is None else iso.kind})
        for name in DETECTORS + ((ONLINE,) if ONLINE in scored.outcomes else ()):
            j = position.get(s.index)
            if name not in scored.outcomes or j is None:
                row.update({f'{name}_{k}': None for k in ('alarm_s', 'delay_s', 'false_alarm',
                                                          'faulty_frames', 'detected_frames')})
                continue
            o, c = scored.outcomes[name][j], scored.counts[name][j]
            row.update({f'{name}_alarm_s': o.alarm_s, f'{name}_delay_s': o.delay_s,
                        f'{name}_false_alarm': o.false_alarm, f'{name}_faulty_frames': c.faulty,
                        f'{name}_detected_frames': c.detected})
        rows.append({k: _fmt(v) for k, v in row.items()})
    return rows


def summary_table(sums: Mapping[str, detection.DetectorSummary], title: str) -> str:
    """Markdown table: one row per detector, the SUMMARY_COLUMNS."""
    head = '| detector | ' + ' | '.join(h for _, h, _ in SUMMARY_COLUMNS) + ' |'
    lines = [title, '', head, '|' + '---|' * (len(SUMMARY_COLUMNS) + 1)]
    for name, s in sums.items():
        cells = []
        for key, _, fmt in SUMMARY_COLUMNS:
            v = getattr(s, key)
            cells.append('-' if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v))
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def envelope_summary(rows: Sequence[Mapping[str, str]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Path following over the envelope, from runs.csv rows: per configuration, for the
    feasible and the infeasible draws (:func:`physical_demand`): runs, crashed runs, runs that
    stayed in lane (of those that did not crash; in % too) and the max |e| percentiles."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for conf in sorted({r['configuration'] for r in rows}):
        out[conf] = {}
        for label, flag in (('feasible', 'true'), ('infeasible', 'false')):
            group = [r for r in rows if r['configuration'] == conf and r['feasible'] == flag]
            done = [r for r in group if r['crashed'] != 'true']
            e = np.array([float(r['max_abs_e_m']) for r in done])
            in_lane = sum(1 for r in done if r['left_lane'] == 'false')

            def pct(q: float, e: np.ndarray = e) -> Optional[float]:
                return float(np.percentile(e, q)) if e.size else None
            out[conf][label] = {
                'runs': len(group), 'crashed': len(group) - len(done), 'in_lane': in_lane,
                'in_lane_pct': 100.0 * in_lane / len(done) if done else None,
                'max_abs_e_p50_m': pct(50), 'max_abs_e_p95_m': pct(95),
                'max_abs_e_max_m': float(e.max()) if e.size else None}
    return out


def envelope_table(env: Mapping[str, Mapping[str, Mapping[str, Any]]], title: str) -> str:
    """Markdown table of :func:`envelope_summary`: a row per configuration and feasibility."""
    def cell(v: Any, fmt: str) -> str:
        return '-' if v is None else fmt.format(v)
    lines = [title, '', '| configuration | draws | runs | crashed | in lane | in lane % | '
             'max abs e p50 m | p95 m | max m |', '|---|---|---|---|---|---|---|---|---|']
    for conf, groups in env.items():
        for label, g in groups.items():
            lines.append(f"| {conf} | {label} | {g['runs']} | {g['crashed']} | {g['in_lane']} | "
                         f"{cell(g['in_lane_pct'], '{:.1f}')} | {cell(g['max_abs_e_p50_m'], '{:.3f}')} | "
                         f"{cell(g['max_abs_e_p95_m'], '{:.3f}')} | {cell(g['max_abs_e_max_m'], '{:.3f}')} |")
    return '\n'.join(lines)


def envelope_text(config: CampaignConfig) -> str:
    """One sentence: what the envelope draws and when a draw counts as feasible."""
    env = config.envelope
    drawn = [f'{k} in [{r[0]:g}, {r[1]:g}]' for k, r in (
        ('speed [m/s]', env.speed_mps), ('mu', env.mu), ('plant mass scale', env.plant_mass_scale),
        ('plant yaw inertia scale', env.plant_yaw_inertia_scale)) if r is not None]
    return (f"Configurations drawn per run: {config.configuration}; operating point: "
            f"{', '.join(drawn) or 'the base scenarios own'}. Feasible: the reference's peak "
            f"lateral acceleration v^2 max|rho| <= {env.feasible_demand:g} mu g.")


def observability_text(observability: Mapping[str, Any], isolation: Mapping[str, Any]) -> str:
    """Two sentences: the unobservable share of the faulty runs, and the isolation's hits."""
    def pct(v: Any) -> str:
        return '-' if v is None else f'{v:.1f} %'
    text = (f"Observability: {observability['unobservable_runs']} of the "
            f"{observability['faulty_runs']} faulty runs never observable "
            f"({pct(observability['unobservable_pct'])}; a fault is observable once its "
            "actuator's output differs from the healthy one by > 3 noise sigma on 3 frames).")
    if isolation['frames'] is not None:
        text += (f" Isolation (the {isolation['detected_runs']} held-out runs the tree detected, "
                 f"decided on {isolation['frames']} frames from the alarm's): failed actuator right "
                 f"{pct(isolation['actuator_accuracy_pct'])}, actuator and kind right "
                 f"{pct(isolation['kind_accuracy_pct'])}.")
    return text


def threshold_text(config, thresholds: dict[str, float]) -> str:
    """One paragraph: the loop, the thresholds used (calibrated or given), the metrics."""
    def th(name: str, det, unit: str = '') -> str:
        value = thresholds.get(name)
        how = ' (calibrated on the training runs)' if det.threshold is None else ''
        return '-' if value is None else f'{value:.4g}{unit}{how}'
    return (f"Loop: {config.configuration}. Alarms: |r| > {th('residual', config.residual, ' m')} on "
            f"{config.residual.debounce} periods; ||g_hat|| > {th('g_hat', config.g_hat)} on "
            f"{config.g_hat.debounce} periods; tree P(faulty) > {th('tree', config.tree_threshold)} "
            f"on {config.tree_threshold.debounce} frames; nothing judged before "
            f"{config.arm_s:g} s. FD rate, loss rate: seed 002 eqs 15, 17 (pooled 20 Hz frames); "
            "FD time: the detector's computation per frame (eq 16).")


def write_campaign(out: Path, data: CampaignData, config: CampaignConfig, wall_s: float,
                   workers: int) -> dict[str, Any]:
    """
    Score ``data`` and write runs.csv, series.npz, summary.json/.md, tree.txt, campaign.yaml
    and crashes/run-<i>.txt (crashed runs: listed and counted, not scored; CampaignError
    after writing runs.csv and the tracebacks if every run crashed).
    """
    out.mkdir(parents=True, exist_ok=True)
    series = {r['index']: r for r in data.scored_results}
    crashed = data.crashed
    spec_of = {s.index: s for s in data.specs}
    if crashed:
        (out / CRASH_DIR).mkdir(exist_ok=True)
        for r in crashed:
            s = spec_of[r['index']]
            (out / crash_file(s.index)).write_text(
                f'run {s.index} ({s.split}): {s.scenario}, {s.duration_s:g} s, noise seed {s.seed}, '
                f'fault {s.fault!r}, configuration {s.configuration}, speed {s.speed_mps}, '
                f'mu {s.mu}, plant mass x {s.mass_scale}, yaw inertia x {s.yaw_inertia_scale}\n'
                f'{r["error"]}\n\n{r["traceback"]}')
    if not series:
        _write_runs_csv(out, run_rows(data, Scored([], {}, {}, None, {}, []), config))
        raise CampaignError(f'every run crashed (tracebacks in {out / CRASH_DIR}); nothing to score')
    scored_all = score(data.specs, series, config, data.seed)
    held_out = scored_all.only(data.specs, 'test')
    rows = run_rows(data, scored_all, config)
    _write_runs_csv(out, rows)
    data.save(out / 'series.npz')
    sums = summaries(held_out)
    done = len(data.results)
    simulated = sum(s.duration_s for s in data.specs if s.index in series)
    notes = list(held_out.notes)
    if crashed:
        held = sum(1 for r in crashed if spec_of[r['index']].split == 'test')
        notes.append(f'{len(crashed)} of the {done} finished runs crashed (runs '
                     f"{', '.join(str(r['index']) for r in crashed)}; tracebacks in {CRASH_DIR}/): "
                     f'not scored; the detectors were trained, calibrated and scored on the '
                     f'other runs ({held} of the crashed runs were held out)')
    summary = {
        'seed': data.seed, 'runs_requested': data.requested_runs, 'runs_completed': done,
        'runs_crashed': len(crashed),
        'crashes': [{'run': r['index'], 'scenario': spec_of[r['index']].scenario,
                     'split': spec_of[r['index']].split, 'error': r['error'],
                     'traceback': crash_file(r['index'])} for r in crashed],
        'complete': data.complete, 'workers': workers, 'configuration': config.configuration,
        'campaign_file': config.source,
        'held_out_runs': len(held_out.runs),
        'held_out_faulty_runs': sum(1 for i in held_out.runs if data.specs[i].fault is not None),
        'wall_time_s': wall_s, 'runs_per_s': done / wall_s if wall_s > 0 else None,
        'simulated_s_per_wall_s': simulated / wall_s if wall_s > 0 else None,
        'detectors': {name: dataclasses.asdict(s) for name, s in sums.items()},
        'detection_rate_by_kind_pct': by_kind(data.specs, held_out),
        'observability': observability_summary(data.specs, scored_all),
        'isolation': isolation_summary(data.specs, held_out),
        'thresholds': held_out.thresholds,
        'calibrated': [name for name, det in (('residual', config.residual), ('g_hat', config.g_hat),
                                              ('tree', config.tree_threshold)) if det.threshold is None],
        'arm_s': config.arm_s, 'tree_params': dataclasses.asdict(config.tree),
        'notes': notes,
    }
    envelope = config.envelope.drawn or len(config.configurations) > 1
    if envelope:
        summary['envelope'] = envelope_summary(rows)
    if held_out.tree is not None:
        summary['tree_importances'] = held_out.tree.importances()
        (out / 'tree.txt').write_text(
            'feature importances (weighted Gini):\n' + ''.join(
                f'  {k}: {v:.3f}\n' for k, v in summary['tree_importances'].items())
            + '\n' + held_out.tree.describe())
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, default=_json_default) + '\n')
    title = (f'Campaign seed {data.seed}: {done}/{data.requested_runs} runs '
             f'({"complete" if data.complete else "INTERRUPTED, partial"}, {len(crashed)} '
             f'crashed{": not scored" if crashed else ""}), detectors scored on '
             f'{summary["held_out_runs"]} held-out runs ({summary["held_out_faulty_runs"]} faulty)')
    table = summary_table(sums, title) + '\n\n' + threshold_text(config, held_out.thresholds)
    table += '\n\n' + observability_text(summary['observability'], summary['isolation'])
    if envelope:
        table += '\n\n' + envelope_table(summary['envelope'], 'Path following over the envelope '
                                          '(all finished runs, both splits)') \
            + '\n\n' + envelope_text(config)
    notes_text = ''.join(f'\nnote: {n}' for n in notes)
    (out / 'summary.md').write_text(table + '\n' + notes_text + '\n')
    (out / 'campaign.yaml').write_text(
        f'# scripts/ftc campaign --runs {data.requested_runs} --seed {data.seed} --campaign '
        f'{config.source}\n' + Path(config.source).read_text())
    summary['table'] = table + notes_text
    return summary


def _write_runs_csv(out: Path, rows: list[dict[str, str]]) -> None:
    detector_columns = [f'{d}_{k}' for d in DETECTORS + (ONLINE,) for k in (
        'alarm_s', 'delay_s', 'false_alarm', 'faulty_frames', 'detected_frames')]
    extra = [k for k in (rows[0] if rows else {}) if k not in RUN_COLUMNS and k not in detector_columns]
    detector_columns = [c for c in detector_columns if not rows or c in rows[0]]
    columns = list(RUN_COLUMNS) + extra + detector_columns
    with open(out / 'runs.csv', 'w', newline='') as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f'not JSON serialisable: {type(value).__name__}')


def run_campaign(out: Path, runs: int, workers: int = 1, seed: int = 0,
                 campaign_file: Optional[str | Path] = None, duration_s: Optional[float] = None,
                 progress: bool = True, backend: str = 'local',
                 address: Optional[str] = None) -> dict[str, Any]:
    """Draw, run, score and write a campaign (module docstring; ``backend``, ``address``:
    :func:`execute`); returns the summary."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise CampaignError(f'--runs must be an integer >= 1, got {runs!r}')
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise CampaignError(f'--workers must be an integer >= 1, got {workers!r}')
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise CampaignError(f'--duration must be a number of seconds > 0, got {duration_s!r}')
    if not 0 <= seed < 2 ** 63:
        raise CampaignError(f'--seed must be an integer in [0, 2^63), got {seed}')
    config = load_campaign(campaign_file)
    specs = draw_runs(config, runs, seed, duration_s)
    bar = RunProgress(len(specs)) if progress else None
    start = time.perf_counter()
    results, interrupted = execute(specs, config, min(workers, len(specs)),
                                   bar.update if bar else None, backend, address)
    wall = time.perf_counter() - start
    if bar:
        bar.finish()
    if interrupted:
        print(f'campaign: interrupted after {len(results)}/{len(specs)} runs; scoring and '
              'writing those', file=sys.stderr)
    if not results:
        raise CampaignError('no run finished; nothing to write')
    data = CampaignData(specs, results, seed, runs)
    summary = write_campaign(out, data, config, wall, workers)
    if data.crashed:
        print(f'campaign: {len(data.crashed)} of {len(results)} runs crashed (tracebacks in '
              f'{out / CRASH_DIR}); the detectors skip them', file=sys.stderr)
    summary['interrupted'] = interrupted
    return summary


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:     # not Linux
        return os.cpu_count() or 1


__all__ = ['CRASH_DIR', 'CampaignConfig', 'CampaignData', 'CampaignError', 'DETECTORS', 'ONLINE', 'RunSpec',
           'by_kind', 'crash_file', 'crash_record', 'default_campaign_file', 'draw_run',
           'draw_runs', 'execute', 'is_crashed', 'load_campaign', 'load_series', 'run_campaign',
           'run_or_crash', 'run_spec', 'score', 'summaries', 'train_tree', 'write_campaign']
