"""
The headless loop of the seed-000 chain as one compiled period loop (issue 13 item 1).

:func:`ftc_tools.headless.run_headless` without a recording runs ``passive_ftc`` and
``no_ftc`` (path tracker -> observer -> fault estimator -> SMC -> allocator) here: the period
of the module docstring of :mod:`ftc_tools.headless`, in numba, calling the kernels the nodes
call (``vehicle_sim._kernel`` truth and RK4 advance, ``vehicle_sim.sensors_kernel``,
``ftc_common.paths`` projection, ``ftc_observer.smo_kernel`` and ``fault_estimator_kernel``,
``ftc_controller.smc_kernel``, ``ftc_allocator.allocation_kernel``) on the state and constant
arrays of the very objects the generic loop builds (the stages' algorithms, the simulation's
plant and sensors): one implementation of every equation, only the wiring between the stages
is written twice, and the equality of the two loops is tested (``test_fused_loop.py``).

The compiled loop does only the normal path. Whatever the generic loop would treat specially
is left to it: :func:`run` returns None (the caller then runs the generic loop from scratch)
when a value a stage reads lies outside its physical range (:mod:`ftc_common.plausibility`,
checked after the run on the recorded values, NaN included), when a kernel reports a
non-finite input or state, a zero wheel load, or when anything raises. So a run either is a
normal one, computed here, or is computed by the generic loop with its holds and counters.
The observer's output-injection gain per speed bin (pole placement, scipy) is computed by the
observer itself: the loop returns to Python at the first period of each new bin and resumes.
"""
from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np
from numba import njit

from ftc_common import topics
from ftc_common.paths import _project_kernel
from ftc_allocator import allocation_kernel as AK
from ftc_allocator.allocation_kernel import allocation_step
from ftc_controller.smc_kernel import smc_step_kernel
from ftc_observer import fault_estimator_kernel as TK
from ftc_observer.fault_estimator_kernel import tde_step
from ftc_observer import smo_kernel as OK_
from ftc_observer.smo_kernel import smo_step
from ftc_tools.series_columns import WIDTH
from vehicle_sim import _kernel as PK
from vehicle_sim import sensors_kernel as SK
from vehicle_sim._kernel import advance_held, py_atan2, py_hypot, truth_outputs
from vehicle_sim.sensors_kernel import measure_kernel

#: configurations whose stages this loop runs, in their order
CHAIN = ('path_tracker', 'observer', 'fault_estimator', 'smc_controller', 'torque_allocator')
CONFIGURATIONS = ('passive_ftc', 'no_ftc')

#: the message fields the stages' plausibility checks may read, (topic, field path), in the
#: order the loop records them per period (the upper command's: those of period k, which the
#: allocator reads at k and the observer and the fault estimator at k+1)
CHECKED: tuple[tuple[str, str], ...] = (
    (topics.SENSED_ODOM, 'pose.pose.position.x'), (topics.SENSED_ODOM, 'pose.pose.position.y'),
    (topics.SENSED_ODOM, 'pose.pose.orientation.z'), (topics.SENSED_ODOM, 'pose.pose.orientation.w'),
    (topics.SENSED_ODOM, 'twist.twist.linear.x'), (topics.SENSED_ODOM, 'twist.twist.linear.y'),
    (topics.PATH_MEASUREMENT, 'lateral_offset'), (topics.PATH_MEASUREMENT, 'heading_error'),
    (topics.PATH_MEASUREMENT, 'curvature'), (topics.PATH_MEASUREMENT, 'longitudinal_speed'),
    (topics.PATH_MEASUREMENT, 'reference_speed'),
    (topics.IMU, 'angular_velocity.z'), (topics.IMU, 'linear_acceleration.x'),
    (topics.IMU, 'linear_acceleration.y'),
    (topics.ACTUATOR_STATE, 'front_steer_angle'), (topics.ACTUATOR_STATE, 'rear_steer_angle'),
    (topics.UPPER_COMMAND, 'front_steer'), (topics.UPPER_COMMAND, 'yaw_moment'),
    (topics.STATE_ESTIMATE, 'sideslip'), (topics.STATE_ESTIMATE, 'yaw_rate'),
    (topics.STATE_ESTIMATE, 'heading_error'), (topics.STATE_ESTIMATE, 'lateral_offset'),
    (topics.STATE_ESTIMATE, 'longitudinal_speed'),
    (topics.STATE_ESTIMATE, 'injection[0]'), (topics.STATE_ESTIMATE, 'injection[1]'),
    (topics.STATE_ESTIMATE, 'injection[2]'), (topics.STATE_ESTIMATE, 'injection[3]'),
    (topics.FAULT_ESTIMATE, 'g_hat[0]'), (topics.FAULT_ESTIMATE, 'g_hat[1]'),
    (topics.FAULT_ESTIMATE, 'g_hat[2]'), (topics.FAULT_ESTIMATE, 'g_hat[3]'),
    (topics.FAULT_ESTIMATE, 'g1_hat_norm'))
N_CHECKED = len(CHECKED)

# result codes of _periods
DONE = 0
NEED_GAIN = 1        # the observer has no gain for this speed bin yet (ctx[C_VX] its speed)
ABNORMAL = 2         # a kernel refused an input or state: the generic loop runs the run

# ctx: the loop's own state between resumptions (float64)
C_K = 0              # next period k
C_S_TRUE = 1         # tracked s of the true projection
C_S_TRACK = 2        # tracked s of the path tracker
C_U0 = 3             # previous upper command: front steer [rad]
C_U1 = 4             # previous upper command: yaw moment [N m]
C_LAST_STEER = 5     # front command the plant held over [t_k-1, t_k]
C_KP = 6             # plant step count
C_VX = 7             # NEED_GAIN: the speed whose bin is missing
N_CTX = 8


@njit(cache=True)
def _periods(ctx, n, period, substeps, dt, reference_speed, use_fault_estimate,
             x, p, u, faults, truth_buf, sensor_consts, z, meas_out, true_table, track_table,
             o_state, o_consts, gains, have_gain, speed_bin, v_min,
             t_state, t_consts, s_consts, s_state, a_consts, a_state, a_block, a_cap,
             series, checked):
    """Periods ctx[C_K]..n of the chain (module docstring); returns DONE, NEED_GAIN or
    ABNORMAL. Every period is computed from the arrays; nothing of a period is changed before
    its gain check, so a NEED_GAIN period is recomputed from its start on resumption."""
    k = int(ctx[C_K])
    kp = int(ctx[C_KP])
    while k <= n:
        # 1. the sample: truth, sensors, the sensed odometry's values
        (t_p, tx, ty, theading, tvx, tvy, tyaw, tslip, tax, tay, tfront, tfront_rate, trear,
         trear_rate, front_applied, rear_applied, rear_torque, yaw_moment_dist, lateral_force,
         torque_mode) = truth_outputs(x, kp, dt, p, u, faults, truth_buf)
        speed = py_hypot(tvx, tvy)      # PlantTruth.speed: CPython's hypot
        (m_yaw, m_ax, m_ay, m_front, m_front_rate, m_rear, m_rear_rate, m_x, m_y, m_heading,
         heading_noisy, m_speed, m_course) = measure_kernel(
            sensor_consts, z[k], tyaw, tax, tay, tfront, tfront_rate, trear, trear_rate, tx,
            ty, theading, speed, tslip, truth_buf[PK.T_OMEGA:PK.T_OMEGA + 4],
            truth_buf[PK.A_TDEL:PK.A_TDEL + 4], meas_out)
        slip = m_course - m_heading
        lin_x = m_speed * math.cos(slip)
        lin_y = m_speed * math.sin(slip)
        qz = math.sin(m_heading / 2)
        qw = math.cos(m_heading / 2)
        # 2. the path tracker's pose (planar_pose) and ground speed
        track_heading = 2.0 * py_atan2(qz, qw)
        vx = math.copysign(py_hypot(lin_x, lin_y), lin_x)
        # the observer's gain of this speed bin (SlidingModeObserver._gain)
        index = int(np.rint(max(vx, v_min) / speed_bin))
        if index < 0 or index >= have_gain.shape[0]:
            return ABNORMAL
        if have_gain[index] == 0:
            ctx[C_K] = k
            ctx[C_KP] = kp
            ctx[C_VX] = vx
            return NEED_GAIN
        # 3. projections: the truth's (metrics) and the tracker's
        (s_t, _, _, _, rho_t, e_t, psi_t, _, _) = _project_kernel(
            true_table, tx, ty, theading, ctx[C_S_TRUE])
        ctx[C_S_TRUE] = s_t
        (s_m, _, _, _, rho, e, psi, _, _) = _project_kernel(
            track_table, m_x, m_y, track_heading, ctx[C_S_TRACK])
        ctx[C_S_TRACK] = s_m
        # 4. observer (eqs 12-15)
        u0 = ctx[C_U0]
        u1 = ctx[C_U1]
        inj0, inj1, inj2, inj3 = smo_step(o_state, o_consts, gains[index], m_yaw, psi, e, vx,
                                          rho, u0, u1, m_rear)
        xh0 = o_state[OK_.S_X]
        xh1 = o_state[OK_.S_X + 1]
        xh2 = o_state[OK_.S_X + 2]
        xh3 = o_state[OK_.S_X + 3]
        # 5. fault estimator (eq 16)
        if not tde_step(t_state, t_consts, xh0, xh1, xh2, xh3, vx, rho, u0, u1, m_rear,
                        inj0, inj1, inj2, inj3):
            return ABNORMAL
        g0 = t_state[TK.S_G]
        g1 = t_state[TK.S_G + 1]
        g2 = t_state[TK.S_G + 2]
        g3 = t_state[TK.S_G + 3]
        g1_norm = math.sqrt(g0 * g0 + g1 * g1)
        # 6. SMC (eqs 17-22): x_c = [beta_hat, measured yaw rate, psi, e]
        sg0 = g0 if use_fault_estimate else 0.0
        sg1 = g1 if use_fault_estimate else 0.0
        out = smc_step_kernel(s_consts, s_state, xh0, m_yaw, psi, e, sg0, sg1, vx, rho, m_rear)
        delta = out[0]
        moment = out[1]
        if out[13]:
            return ABNORMAL
        # 7. allocator (eqs 23-32)
        status, kf, achieved, _, _, _ = allocation_step(
            a_consts, a_state, a_block, a_cap, False, moment, m_front, m_ax, m_ay, vx,
            reference_speed, xh0, g1_norm, m_rear)
        if status != AK.OK:
            return ABNORMAL
        # 8. the sample's series (headless._sample) and checked values
        row = series[k]
        c = 0
        for v in (k * period, e_t, psi_t, tslip, tyaw, tvx, rho_t, tfront, trear, tx, ty):
            row[c] = v
            c += 1
        for i in range(4):
            row[c] = truth_buf[PK.A_TDEL + i]
            c += 1
        row[c] = yaw_moment_dist
        row[c + 1] = (front_applied - ctx[C_LAST_STEER]) if k else 0.0
        c += 2
        for v in (e, psi, vx, rho, m_yaw, m_x, m_y, m_front):
            row[c] = v
            c += 1
        for i in range(4):
            row[c] = meas_out[SK.O_TORQUE + i]
            c += 1
        for v in (xh0, xh1, xh2, xh3, xh1 - m_yaw, xh2 - psi, xh3 - e, g0, g1, g2, g3,
                  moment, delta):
            row[c] = v
            c += 1
        for i in range(4):
            row[c] = a_block[AK.O_TORQUE, i]
            c += 1
        row[c] = kf
        row[c + 1] = achieved
        for i in range(4):
            row[c + 2 + i] = math.nan
        c += 6
        if c != series.shape[1]:
            return ABNORMAL
        chk = checked[k]
        j = 0
        for v in (m_x, m_y, qz, qw, lin_x, lin_y, e, psi, rho, vx, reference_speed, m_yaw,
                  m_ax, m_ay, m_front, m_rear, delta, moment, xh0, xh1, xh2, xh3, vx,
                  inj0, inj1, inj2, inj3, g0, g1, g2, g3, g1_norm):
            chk[j] = v
            j += 1
        # 9. the commands held over [t_k, t_k+1]
        if k < n:
            code = advance_held(x, kp, substeps, dt, p, u, faults, delta, 0.0, 0.0, 0.0,
                                a_block[AK.O_TORQUE])
            if code != PK.ADVANCED:
                return ABNORMAL
            kp += substeps
            ctx[C_LAST_STEER] = delta
        ctx[C_U0] = delta
        ctx[C_U1] = moment
        k += 1
    ctx[C_K] = k
    ctx[C_KP] = kp
    return DONE


def supported(configuration: str, stages: list) -> bool:
    """True if this loop runs ``configuration`` with these stages (HeadlessStage list, in
    order) exactly as the generic loop would."""
    if configuration not in CONFIGURATIONS or tuple(s.name for s in stages) != CHAIN:
        return False
    observer = stages[1]
    if observer.p.get('estimator') != 'smo' or not hasattr(observer.algorithm, '_gain'):
        return False
    if stages[4].p.get('use_isolation'):
        return False
    return all(_bounds(s) is not None for s in stages)


def _bounds(stage) -> Optional[dict]:
    """(topic, field path) -> (lo, hi) of a stage's plausibility checks; None if one reads a
    field :data:`CHECKED` does not record."""
    out = {}
    for _, topic, fields in stage._checks:
        for path, _, lo, hi, size, _ in fields:
            names = [path] if size is None else [f'{path}[{i}]' for i in range(size)]
            for name in names:
                key = (topic, name)
                if key not in CHECKED:
                    return None
                out[key] = (lo, hi)
    return out


def run(sim: Any, stages: list, n: int, reference_route: Any) -> Optional[tuple[np.ndarray, int]]:
    """The series table (n + 1, WIDTH) of the run, or None when the generic loop must run it
    (module docstring). ``sim`` and ``stages`` are fresh (k = 0) and are advanced here."""
    tracker, observer, estimator, smc, allocator = (s.algorithm for s in stages)
    lo = np.full(N_CHECKED, -np.inf)
    hi = np.full(N_CHECKED, np.inf)
    index = {key: i for i, key in enumerate(CHECKED)}
    for stage in stages:
        for key, (a, b) in _bounds(stage).items():
            lo[index[key]] = max(lo[index[key]], a)
            hi[index[key]] = min(hi[index[key]], b)
    try:
        tracker.use(reference_route)
        plant, sensors = sim.plant, sim.sensors
        # the noise of samples 0..n, drawn as Sensors.measure draws it (16 and 4 per sample)
        z = np.empty((n + 1, SK.N_DRAWS))
        z[:, :SK.N_MAIN_DRAWS] = sensors._rng.standard_normal((n + 1, SK.N_MAIN_DRAWS))
        z[:, SK.Z_TORQUE:] = sensors._torque_rng.standard_normal((n + 1, SK.N_DRAWS - SK.Z_TORQUE))
        op = observer.params
        bins = int(math.ceil(200.0 / op.speed_bin)) + 2
        gains = np.zeros((bins, 4, 3))
        have = np.zeros(bins, dtype=np.int64)
        ctx = np.zeros(N_CTX)
        ctx[C_S_TRUE] = 0.0 if sim._s_true is None else sim._s_true
        ctx[C_S_TRACK] = tracker._s
        ctx[C_KP] = plant._k
        series = np.empty((n + 1, WIDTH))
        checked = np.empty((n + 1, N_CHECKED))
        use_g = bool(stages[3].p['use_fault_estimate'])
        while True:
            code = _periods(
                ctx, n, sim.scenario.control_period_s, sim.substeps, plant.dt,
                float(tracker.reference_speed), use_g, plant._x, plant._p, plant._u,
                plant._table, np.empty(PK.N_TRUTH), sensors._consts, z, np.empty(SK.N_OUT),
                sim.path._table, tracker.path._table, observer._state, observer._consts,
                gains, have, float(op.speed_bin), float(op.v_min), estimator._state,
                estimator._consts, smc._consts, smc._state, allocator._consts,
                allocator._state, np.empty((AK.N_OUT, 4)), np.zeros(4), series, checked)
            if code == DONE:
                break
            if code != NEED_GAIN:
                return None
            vx = float(ctx[C_VX])
            i = round(max(vx, op.v_min) / op.speed_bin)
            if not 0 <= i < bins or have[i] or \
                    int(np.rint(max(vx, op.v_min) / op.speed_bin)) != i:
                return None
            gains[i] = observer._gain(vx)
            have[i] = 1
    except Exception:   # noqa: BLE001 - the generic loop runs it (and records the exception)
        return None
    if not bool(np.all((checked >= lo) & (checked <= hi))):
        return None     # a stage would have held there: the generic loop runs it
    return series, n + 1
