"""The command gate between the controllers and the vehicle (pure python, no rclpy).

As a vehicle's command gate does (Autoware's vehicle_cmd_gate: heartbeat timeout, then an
emergency command), it passes the controllers' commands on unchanged while they come, and
takes over when they stop:

* Each sample t_k of the vehicle (its odometry) is a tick. A required command whose newest
  stamp is more than ``missing_periods`` periods older than the tick (commands of
  t_k-N ... t_k-1 all missing) puts the gate into *safe* mode, reported naming the command and
  the silent nodes (those whose heartbeat, any output, is that old).
* In safe mode the gate answers every tick itself, stamped t_k: steering held at the last
  valid command (front and rear), and every wheel torque ramped from its last command towards
  ``brake_torque_nm`` at ``brake_ramp_nm_s`` (a torque per wheel, within the motors' limit),
  then towards 0 once the vehicle is below ``stop_speed_m_s`` (in-wheel motors would drive a
  stopped car backwards). The controllers' commands are not passed on meanwhile.
* Once every required command has come on time (stamped with the tick it answers) for
  ``recover_periods`` ticks in a row, the gate passes them on again (reported).

In a period whose commands all come, the gate is the identity: the vehicle gets exactly the
controllers' numbers (the headless runner, which has no gate, gives the same run).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ftc_common.params import param

#: a command as the gate keeps it: wheel_torques as (front_left, front_right, rear_left,
#: rear_right) [N m]; the steering commands as whatever the caller gives (held as they are)
Values = object


@dataclass(frozen=True)
class GateParams:
    """Safe-command parameters (config/command_gate.yaml)."""

    missing_periods: int = param(3, "periods a required command may be missing before the safe command",
                                 1, 1000)
    recover_periods: int = param(10, "periods of on-time commands after which they are passed on again",
                                 1, 100000)
    brake_torque_nm: float = param(-150.0, "wheel torque the safe command ramps to [N m] (<= 0: braking)",
                                   -2000.0, 0.0)
    brake_ramp_nm_s: float = param(600.0, "rate of the safe command's torque ramp [N m/s]", 1.0, 1.0e6)
    stop_speed_m_s: float = param(0.5, "below this speed the safe torque ramps to 0 [m/s]", 0.0, 10.0)


@dataclass
class Decision:
    """What the gate does at a tick: ``safe`` commands to publish stamped with the tick
    (name -> Values; empty while passing on) and ``event`` text when its mode changes."""

    safe: dict[str, Values] = field(default_factory=dict)
    event: str = ""
    entered_safe: bool = False
    left_safe: bool = False


class CommandGate:
    """Pass-through with a heartbeat timeout (see module docstring)."""

    def __init__(self, params: GateParams, required: tuple[str, ...], period_s: float,
                 heartbeats: tuple[str, ...] = (), motor_torque_max: float = float("inf")) -> None:
        if not required:
            raise ValueError("the command gate needs at least one required command")
        if abs(params.brake_torque_nm) > motor_torque_max:
            raise ValueError(f"brake_torque_nm {params.brake_torque_nm:g} N m exceeds the motors' "
                             f"limit {motor_torque_max:g} N m")
        self.p, self.required, self.period_ns = params, tuple(required), int(round(period_s * 1e9))
        self.heartbeats = tuple(heartbeats)
        self.last: dict[str, tuple[int, Values]] = {}     # name -> (stamp, newest valid values)
        self.beat_ns: dict[str, int] = {}                 # node -> newest output stamp
        self.tick_ns: int | None = None
        self.first_ns: int | None = None                  # the first tick (commands are due from it)
        self.safe = False
        self.on_time = 0                                  # consecutive ticks with every command on time
        self._answered: set[str] = set()                  # required commands stamped tick_ns
        self._torque: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        self.safe_periods = 0

    # ---- inputs ----------------------------------------------------------------------------
    def heartbeat(self, node: str, stamp_ns: int) -> None:
        self.beat_ns[node] = max(stamp_ns, self.beat_ns.get(node, -1))

    def command(self, name: str, stamp_ns: int, values: Values) -> bool:
        """A controller's command; True if it is to be passed on (not in safe mode, and not
        older than the newest one of its kind)."""
        newest = self.last.get(name)
        if newest is not None and stamp_ns < newest[0]:
            return False
        self.last[name] = (stamp_ns, values)
        if stamp_ns == self.tick_ns and name in self.required:
            self._answered.add(name)
        return not self.safe

    def tick(self, stamp_ns: int, speed_m_s: float) -> Decision:
        """Sample t_k of the vehicle: judge the period before it, and answer it if in safe mode."""
        decision = Decision()
        if self.tick_ns is not None and stamp_ns <= self.tick_ns:
            return decision                                # a repeated or older sample
        previous, self.tick_ns = self.tick_ns, stamp_ns
        if self.first_ns is None:
            self.first_ns = stamp_ns
        if previous is not None:
            on_time = set(self.required) <= self._answered
            self.on_time = self.on_time + 1 if on_time else 0
        self._answered = {n for n in self.required if self.last.get(n, (-1,))[0] == stamp_ns}
        if not self.safe:
            missing = [n for n in self.required if self._periods_missing(n, stamp_ns) >= self.p.missing_periods]
            if missing:
                self.safe, self.on_time = True, 0
                self._torque = tuple(self.last["wheel_torques"][1]) if "wheel_torques" in self.last \
                    else (0.0, 0.0, 0.0, 0.0)
                decision.entered_safe = True
                decision.event = self._silence(missing, stamp_ns)
        elif self.on_time >= self.p.recover_periods:
            self.safe = False
            decision.left_safe = True
            decision.event = (f"commands on time again for {self.on_time} periods; passing the "
                              f"controllers' commands on from t={stamp_ns * 1e-9:.3f} s")
        if self.safe:
            self.safe_periods += 1
            decision.safe = self._safe_command(speed_m_s)
        return decision

    # ---- the safe command ------------------------------------------------------------------
    def _periods_missing(self, name: str, stamp_ns: int) -> int:
        """Periods t_j < t_k without a command of ``name`` since its newest one (all, if none
        came yet, counted from the first tick)."""
        newest = self.last.get(name)
        if newest is None:
            return (stamp_ns - self.first_ns) // self.period_ns
        return max(0, (stamp_ns - newest[0]) // self.period_ns - 1)

    def _silence(self, missing: list[str], stamp_ns: int) -> str:
        limit = stamp_ns - self.p.missing_periods * self.period_ns
        silent = [n for n in self.heartbeats if self.beat_ns.get(n, -1) < limit]
        last = {n: self.last[n][0] * 1e-9 for n in missing if n in self.last}
        when = ", ".join(f"{n} (last for t={t:.3f} s)" for n, t in last.items()) or ", ".join(missing)
        nodes = ", ".join(f"{n} (last output {'t=%.3f s' % (self.beat_ns[n] * 1e-9) if n in self.beat_ns else 'never'})"
                          for n in silent) or "none named (their heartbeats are recent)"
        return (f"no {', '.join(missing)} command for {self.p.missing_periods} periods at "
                f"t={stamp_ns * 1e-9:.3f} s: {when}; silent: {nodes}; safe command: steering held, "
                f"torques ramped to {self.p.brake_torque_nm:g} N m")

    def _safe_command(self, speed_m_s: float) -> dict[str, Values]:
        target = self.p.brake_torque_nm if speed_m_s > self.p.stop_speed_m_s else 0.0
        step = self.p.brake_ramp_nm_s * self.period_ns * 1e-9
        self._torque = tuple(t + max(-step, min(step, target - t)) for t in self._torque)
        out: dict[str, Values] = {"wheel_torques": self._torque}
        # None: no steering command came yet, so none to hold (the caller sends straight ahead)
        out["front_steer"] = self.last["front_steer"][1] if "front_steer" in self.last else None
        if "rear_steer" in self.last:
            out["rear_steer"] = self.last["rear_steer"][1]
        return out
