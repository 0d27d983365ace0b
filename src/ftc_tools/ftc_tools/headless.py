"""
Headless closed loop: the seed-000 chain (or the baseline) on the plant, without ROS.

:func:`run_headless` steps :class:`vehicle_sim.simulation.Simulation` and the pure algorithm
modules in exactly the order and with exactly the inputs the node graph uses in one 10 ms
lockstep period k (so a headless figure and a graph figure of the same scenario agree):

1. the simulator's sample k: sensed path projection (lateral offset e, heading error psi,
   curvature rho), measured speed vx = measurement.speed, reference speed, IMU
   (yaw rate, ax, ay) and actuator state (front/rear road-wheel angles);
2. observer (:class:`ftc_observer.smo.SlidingModeObserver`):
   ``step(y=[yaw rate, psi, e], vx, rho, u_prev)``, u_prev = SMC output of period k-1
   ([delta_f, DeltaMz], zeros at k = 0) -> x_hat_k, injection;
3. fault estimator (:class:`ftc_observer.fault_estimator.TimeDelayEstimator`):
   ``step(x_hat_k, vx, rho, u_prev, injection)`` -> g_hat_k;
4. SMC (:class:`ftc_controller.smc.SlidingModeController`):
   ``step([beta_hat, yaw rate (IMU), psi, e], vx, rho, g_hat)`` with g_hat = g_hat_k
   (passive_ftc) or zeros (no_ftc); SmcParams.mu_road = scenario mu; delta_f goes to the plant;
5. allocator (:class:`ftc_allocator.allocation.TorqueAllocator`):
   ``step(DeltaMz, measured front angle, ax, ay, vx, v_ref, beta_hat, ||g_hat_k[:2]||,
   measured rear angle)``, AllocatorParams.mu_road = scenario mu; no_ftc: kf_mode 'fixed'
   (kf 0.5); the torques go to the plant;
6. the plant holds PlantInputs(front_steer, wheel_torque) over the period.

Configurations: ``passive_ftc`` (above), ``no_ftc`` (g_hat forced to 0 in the SMC and kf fixed
at 0.5, the paper's "Without FTC", EQUATIONS.md 1.10; the observer and the estimator still
run and are recorded) and ``nominal`` (the baseline LQR of :mod:`ftc_controller.baseline`,
built like ``baseline_node``: BaselineParams.from_vehicle(vehicle) with the node config's
weights, which equal the dataclass defaults; no observer).

``overrides`` changes algorithm parameters per stage, applied to the defaults (after mu_road
and the no_ftc kf mode, so an override wins):
``{'observer': {...SmoParams}, 'tde': {...TdeParams}, 'smc': {...SmcParams},
'allocator': {...AllocatorParams}, 'baseline': {...BaselineParams}}``.

``python -m ftc_tools.headless`` prints the acceptance metrics of a scenario x configuration
matrix (:func:`acceptance_metrics`, :func:`format_matrix`). Pure python: no rclpy.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field, fields, replace
import math
import sys
import time
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from ftc_allocator.allocation import AllocatorParams, TorqueAllocator
from ftc_common.design_model import DesignParams
from ftc_common.vehicle import load_vehicle_params
from ftc_controller.baseline import BaselineController, BaselineParams
from ftc_controller.smc import SlidingModeController, SmcParams
from ftc_observer.estimation_metrics import correlation, estimate_lag_s, rms_error
from ftc_observer.fault_estimator import TdeParams, TimeDelayEstimator
from ftc_observer.smo import SlidingModeObserver, SmoParams
from vehicle_sim.plant import PlantInputs
from vehicle_sim.scenario import Scenario, load_scenario
from vehicle_sim.simulation import Simulation

FloatArray = NDArray[np.float64]

CONFIGURATIONS = ('passive_ftc', 'no_ftc', 'nominal')
STAGES = ('observer', 'tde', 'smc', 'allocator', 'baseline')
#: Scenarios of the default matrix (seed 000 cases and their fault-free variants).
DEFAULT_SCENARIOS = ('chen2019_case1_lane_change', 'chen2019_case1_lane_change_nofault',
                     'chen2019_case2_circle', 'chen2019_case2_circle_nofault')


@dataclass
class HeadlessRun:
    """
    Per-period series of one headless run (n samples, sample k at t_k = k*period).

    Truth (for metrics): ``lateral_offset`` e [m], ``heading_error`` psi [rad] (true pose
    projected on the path), ``sideslip`` beta [rad], ``yaw_rate`` [rad/s], ``vx`` [m/s],
    ``curvature`` rho [1/m] at the true projection, ``reference_yaw_rate`` = vx*rho [rad/s].
    Estimates (NaN for ``nominal``): ``x_hat`` (n, 4) [beta, gamma, psi, e], ``g_hat`` (n, 4)
    (units of x_dot; g_hat_k as computed, also for no_ftc where the SMC gets zeros).
    Commands computed at t_k and held over [t_k, t_k+1]: ``front_steer_cmd`` [rad],
    ``yaw_moment_cmd`` DeltaMz [N m] (NaN for nominal), ``yaw_moment_achieved`` Bx*Fx of the
    allocator [N m], ``wheel_torque_cmd`` (n, 4) [N m], ``kf`` [-].
    Plant at t_k: ``front_steer_angle`` [rad] (actual road-wheel angle),
    ``applied_torque`` (n, 4) [N m] (delivered by the motors).
    Injected fault effect at t_k: ``fault_yaw_moment`` [N m] (additive yaw moment of
    dynamic_input faults, ``PlantTruth.yaw_moment_disturbance``; its design-model image is
    g[1] = M_d/Iz), ``fault_steer_error`` [rad] = angle the front servo tracks after the fault
    minus the command it received (steering faults; 0 when fault-free).
    """

    scenario: Scenario
    configuration: str
    params: dict[str, Any]
    t: FloatArray
    lateral_offset: FloatArray
    heading_error: FloatArray
    sideslip: FloatArray
    yaw_rate: FloatArray
    vx: FloatArray
    curvature: FloatArray
    reference_yaw_rate: FloatArray
    x_hat: FloatArray
    g_hat: FloatArray
    front_steer_cmd: FloatArray
    yaw_moment_cmd: FloatArray
    yaw_moment_achieved: FloatArray
    wheel_torque_cmd: FloatArray
    kf: FloatArray
    front_steer_angle: FloatArray
    applied_torque: FloatArray
    fault_yaw_moment: FloatArray
    fault_steer_error: FloatArray
    wall_time_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def period(self) -> float:
        return self.scenario.control_period_s

    @property
    def fault_onset_s(self) -> Optional[float]:
        """Earliest fault onset of the scenario [s] (None if fault-free)."""
        onsets = [f.onset_s for f in self.scenario.faults]
        return min(onsets) if onsets else None

    @property
    def beta_hat(self) -> FloatArray:
        return self.x_hat[:, 0]

    @property
    def iz(self) -> float:
        return float(self.params['design'].Iz)


def _as_field_value(value: Any) -> Any:
    return tuple(value) if isinstance(value, (list, np.ndarray)) else value


def _with(params: Any, changes: Optional[Mapping[str, Any]], stage: str) -> Any:
    """dataclasses.replace with a clear error for an unknown field name."""
    if not changes:
        return params
    names = {f.name for f in fields(params)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise ValueError(f"overrides['{stage}']: unknown field(s) {', '.join(unknown)} of "
                         f"{type(params).__name__}; allowed: {', '.join(sorted(names))}")
    return replace(params, **{k: _as_field_value(v) for k, v in changes.items()})


def stage_params(scenario: Scenario, configuration: str,
                 overrides: Optional[Mapping[str, Mapping[str, Any]]] = None) -> dict[str, Any]:
    """
    The parameter dataclasses a configuration runs with on a scenario.

    Defaults of each module, then the graph's run-time settings (mu_road = scenario mu in the
    SMC and the allocator, kf_mode 'fixed' for no_ftc), then ``overrides`` per stage. The
    result holds 'vehicle', 'design' and the stages the configuration runs; overrides of the
    other stages are validated but unused. Unknown stages or fields raise ValueError.
    """
    if configuration not in CONFIGURATIONS:
        raise ValueError(f'configuration {configuration!r} is not allowed; allowed: '
                         f'{", ".join(CONFIGURATIONS)}')
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(STAGES))
    if unknown:
        raise ValueError(f"overrides: unknown stage(s) {', '.join(unknown)}; allowed: "
                         f"{', '.join(STAGES)}")
    vehicle = load_vehicle_params(scenario.vehicle, scenario.vehicle_overrides)
    alloc = AllocatorParams(mu_road=scenario.mu)
    if configuration == 'no_ftc':
        alloc = replace(alloc, kf_mode='fixed')
    # Every stage is built (and its overrides checked) whatever the configuration, so one
    # overrides dict serves a whole matrix; a configuration uses only its own stages.
    built = {
        'observer': _with(SmoParams(), overrides.get('observer'), 'observer'),
        'tde': _with(TdeParams(), overrides.get('tde'), 'tde'),
        'smc': _with(SmcParams(mu_road=scenario.mu), overrides.get('smc'), 'smc'),
        'allocator': _with(alloc, overrides.get('allocator'), 'allocator'),
        'baseline': _with(BaselineParams.from_vehicle(vehicle), overrides.get('baseline'),
                          'baseline'),
    }
    used = ('baseline',) if configuration == 'nominal' else ('observer', 'tde', 'smc',
                                                              'allocator')
    out: dict[str, Any] = {'vehicle': vehicle, 'design': DesignParams.from_vehicle(vehicle)}
    out.update((name, built[name]) for name in used)
    return out


def run_headless(scenario_name_or_path: str | Scenario, configuration: str,
                 overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 duration_s: Optional[float] = None) -> HeadlessRun:
    """
    Run one scenario with one configuration headlessly (module docstring for the loop).

    :param scenario_name_or_path: shipped scenario name, YAML path or a loaded Scenario
    :param configuration: 'passive_ftc', 'no_ftc' or 'nominal'
    :param overrides: per-stage parameter overrides (see :func:`stage_params`)
    :param duration_s: stop earlier than the scenario's duration (short test runs)
    """
    scenario = scenario_name_or_path if isinstance(scenario_name_or_path, Scenario) \
        else load_scenario(scenario_name_or_path)
    params = stage_params(scenario, configuration, overrides)
    sim = Simulation(scenario)
    period = scenario.control_period_s
    n = sim.n_steps if duration_s is None else min(sim.n_steps, int(round(duration_s / period)))
    design = params['design']

    baseline = obs = tde = smc = alloc = None
    if configuration == 'nominal':
        baseline = BaselineController(params['baseline'])
    else:
        obs = SlidingModeObserver(design, params['observer'], period=period)
        tde = TimeDelayEstimator(design, params['tde'], period=period)
        smc = SlidingModeController(design, params['smc'], period=period)
        alloc = TorqueAllocator(params['vehicle'], params['allocator'], period=period)
    use_g_hat = configuration == 'passive_ftc'

    rec = {name: np.full(n, np.nan) for name in (
        't', 'lateral_offset', 'heading_error', 'sideslip', 'yaw_rate', 'vx', 'curvature',
        'front_steer_cmd', 'yaw_moment_cmd', 'yaw_moment_achieved', 'kf',
        'front_steer_angle', 'fault_yaw_moment', 'fault_steer_error')}
    for name in ('x_hat', 'g_hat', 'wheel_torque_cmd', 'applied_torque'):
        rec[name] = np.full((n, 4), np.nan)

    u_prev = np.zeros(2)
    last_cmd_steer = 0.0   # command the plant held over [t_{k-1}, t_k]
    start = time.perf_counter()
    for k in range(n):
        out = sim.outputs()
        meas, sensed, truth = out.measurement, out.sensed, out.truth
        e, psi, rho = sensed.lateral_offset, sensed.heading_error, sensed.curvature
        vx, v_ref = meas.speed, out.reference_speed
        if baseline is not None:
            b = baseline.step(e, psi, rho, vx, meas.yaw_rate, v_ref)
            steer, torque = b.front_steer, np.asarray(b.wheel_torque, dtype=float)
        else:
            o = obs.step(np.array([meas.yaw_rate, psi, e]), vx, rho, u_prev)
            g_hat = tde.step(o.x_hat, vx, rho, u_prev, o.injection)
            x_c = np.array([o.x_hat[0], meas.yaw_rate, psi, e])
            c = smc.step(x_c, vx, rho, g_hat if use_g_hat else np.zeros(4))
            a = alloc.step(yaw_moment=c.yaw_moment, front_steer=meas.front_steer_angle,
                           ax=meas.ax, ay=meas.ay, vx=vx, v_ref=v_ref, beta_hat=o.x_hat[0],
                           g1_norm=float(np.linalg.norm(g_hat[:2])),
                           rear_steer=meas.rear_steer_angle)
            steer, torque = c.front_steer, np.asarray(a.torque, dtype=float)
            u_prev = np.array([c.front_steer, c.yaw_moment])
            rec['x_hat'][k] = o.x_hat
            rec['g_hat'][k] = g_hat
            rec['yaw_moment_cmd'][k] = c.yaw_moment
            rec['yaw_moment_achieved'][k] = a.yaw_moment_achieved
            rec['kf'][k] = a.kf
        true = out.true
        rec['t'][k] = out.t
        rec['lateral_offset'][k] = true.lateral_offset
        rec['heading_error'][k] = true.heading_error
        rec['sideslip'][k] = truth.sideslip
        rec['yaw_rate'][k] = truth.yaw_rate
        rec['vx'][k] = truth.vx
        rec['curvature'][k] = true.curvature
        rec['front_steer_cmd'][k] = steer
        rec['wheel_torque_cmd'][k] = torque
        rec['front_steer_angle'][k] = truth.front_steer_angle
        rec['applied_torque'][k] = truth.applied_torque
        rec['fault_yaw_moment'][k] = truth.yaw_moment_disturbance
        # servo target after the fault vs the command held over the last period (k = 0: none)
        rec['fault_steer_error'][k] = (truth.front_steer_applied - last_cmd_steer) if k else 0.0
        sim.step(PlantInputs(front_steer=steer, wheel_torque=torque))
        last_cmd_steer = steer
    wall = time.perf_counter() - start
    return HeadlessRun(scenario=scenario, configuration=configuration, params=params,
                       reference_yaw_rate=rec['vx'] * rec['curvature'], wall_time_s=wall,
                       **rec)


# --- acceptance metrics ------------------------------------------------------------------


def _deg(x: float) -> float:
    return math.degrees(x)


def acceptance_metrics(run: HeadlessRun, lag_window_s: float = 0.5) -> dict[str, Optional[float]]:
    """
    Acceptance figures of one run (angles in deg, None where not applicable).

    max_abs_e_m, heading_min_deg / heading_max_deg, max_abs_sideslip_deg (truth);
    sideslip_rms_err_deg and sideslip_lag_s (beta_hat vs the true sideslip over the whole
    run, estimation_metrics.rms_error / estimate_lag_s within +-lag_window_s;
    sideslip_lag_at_edge = 1.0 when the best shift is at the edge of that window, i.e. the
    estimate has no correlation peak with the truth and the lag means nothing);
    g_corr: correlation of g_hat[1] with the injected yaw-moment disturbance / Iz from the
    fault onset on (dynamic_input faults only);
    max_abs_steer_deg (command), max_abs_yaw_moment_nm (SMC DeltaMz command),
    max_abs_torque_nm (wheel torque command); final_abs_e_m (|e| at the end).
    """
    m: dict[str, Optional[float]] = {
        'max_abs_e_m': float(np.max(np.abs(run.lateral_offset))),
        'final_abs_e_m': float(abs(run.lateral_offset[-1])),
        'heading_min_deg': _deg(float(np.min(run.heading_error))),
        'heading_max_deg': _deg(float(np.max(run.heading_error))),
        'max_abs_sideslip_deg': _deg(float(np.max(np.abs(run.sideslip)))),
        'sideslip_rms_err_deg': None, 'sideslip_lag_s': None, 'sideslip_lag_at_edge': None,
        'g_corr': None,
        'max_abs_steer_deg': _deg(float(np.max(np.abs(run.front_steer_cmd)))),
        'max_abs_yaw_moment_nm': None,
        'max_abs_torque_nm': float(np.max(np.abs(run.wheel_torque_cmd))),
    }
    beta_hat = run.beta_hat
    if np.all(np.isfinite(beta_hat)):
        m['sideslip_rms_err_deg'] = _deg(rms_error(beta_hat, run.sideslip))
        try:
            lag = estimate_lag_s(run.t, beta_hat, run.sideslip, lag_window_s)
            m['sideslip_lag_s'] = lag
            m['sideslip_lag_at_edge'] = float(abs(lag) >= lag_window_s - 0.5 * run.period)
        except ValueError:
            pass
        m['max_abs_yaw_moment_nm'] = float(np.max(np.abs(run.yaw_moment_cmd)))
    onset = run.fault_onset_s
    md = run.fault_yaw_moment
    if onset is not None and np.all(np.isfinite(run.g_hat)) and np.any(md != 0.0):
        sel = run.t >= onset
        try:
            m['g_corr'] = correlation(run.g_hat[sel, 1], md[sel] / run.iz)
        except ValueError:
            pass
    return m


#: (key, column header, format) of the printed matrix.
COLUMNS = (('max_abs_e_m', 'max|e| m', '{:.3f}'),
           ('heading_min_deg', 'psi min', '{:.2f}'),
           ('heading_max_deg', 'psi max', '{:.2f}'),
           ('max_abs_sideslip_deg', 'max|beta|', '{:.2f}'),
           ('sideslip_rms_err_deg', 'beta rms', '{:.3f}'),
           ('sideslip_lag_s', 'beta lag', '{:.3f}'),
           ('g_corr', 'g corr', '{:.3f}'),
           ('max_abs_steer_deg', 'max|df|', '{:.2f}'),
           ('max_abs_yaw_moment_nm', 'max|Mz|', '{:.0f}'),
           ('max_abs_torque_nm', 'max|T|', '{:.0f}'))


def format_matrix(rows: Sequence[tuple[str, str, Mapping[str, Optional[float]]]]) -> str:
    """Table of (scenario, configuration, metrics) rows; deg for angles, '-' for n/a."""
    name_w = max([len('scenario')] + [len(r[0]) for r in rows])
    conf_w = max([len('config')] + [len(r[1]) for r in rows])
    head = f"{'scenario':<{name_w}}  {'config':<{conf_w}}" + ''.join(
        f'  {h:>9}' for _, h, _ in COLUMNS)
    lines = [head, '-' * len(head)]
    for scen, conf, met in rows:
        def cell(key: str, fmt: str) -> str:
            if met.get(key) is None:
                return '-'
            mark = '*' if key == 'sideslip_lag_s' and met.get('sideslip_lag_at_edge') else ''
            return fmt.format(met[key]) + mark
        cells = ''.join(f'  {cell(k, fmt):>9}' for k, _, fmt in COLUMNS)
        lines.append(f'{scen:<{name_w}}  {conf:<{conf_w}}{cells}')
    lines.append('units: e m; psi, beta, beta rms, df deg; beta lag s; Mz, T N m. '
                 'beta rms/lag: SMO estimate vs truth (* lag at the search edge: no '
                 'correlation peak); g corr: g_hat[1] vs M_d/Iz from onset.')
    return '\n'.join(lines)


def metrics_matrix(scenarios: Sequence[str] = DEFAULT_SCENARIOS,
                   configurations: Sequence[str] = CONFIGURATIONS,
                   overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                   progress: bool = False) -> list[tuple[str, str, dict[str, Optional[float]]]]:
    """Run every scenario x configuration and return (scenario, configuration, metrics)."""
    rows = []
    for scen in scenarios:
        for conf in configurations:
            run = run_headless(scen, conf, overrides)
            rows.append((run.scenario.name, conf, acceptance_metrics(run)))
            if progress:
                print(f'  {run.scenario.name} {conf}: {run.wall_time_s:.1f} s', file=sys.stderr)
    return rows


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m ftc_tools.headless',
        description='Headless seed-000 chain on the plant: acceptance-metrics matrix.')
    parser.add_argument('--scenarios', nargs='+', default=list(DEFAULT_SCENARIOS),
                        help='scenario names or YAML paths (default: seed 000 cases 1, 2 and '
                             'their nofault variants)')
    parser.add_argument('--configs', nargs='+', default=list(CONFIGURATIONS),
                        choices=CONFIGURATIONS)
    parser.add_argument('--quiet', action='store_true', help='no per-run progress on stderr')
    args = parser.parse_args(argv)
    rows = metrics_matrix(args.scenarios, args.configs, progress=not args.quiet)
    print(format_matrix(rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
