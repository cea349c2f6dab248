"""Step the plant's compiled 100 Hz tick from numpy buffers, and stop it when it diverges.

:class:`PlantSimulator` compiles :attr:`Plant.tick` once (through the content-hashed cache
of :mod:`slungload.core.codegen`, or uncompiled with a warning when no C compiler is
present), binds numpy arrays to its inputs and outputs, and checks each tick:

* a command or wind that is not finite stops it before the tick ("NaN in a command");
* a state that is not finite, a swing angle beyond ``max_swing_deg`` (the paper's
  parametrisation ends at +-90 deg), a vehicle tilted beyond ``max_tilt_deg``, a cable
  stretched beyond ``max_stretch_fraction`` of its length, or cables switching between
  slack and taut more than ``max_slack_switches_per_s`` times in the last second stop it
  with :class:`SimulationDiverged`, saying what and when.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from slungload.core.codegen import BufferedCall, CompiledFunction, compile_function
from slungload.model.plant import MONITOR_NAMES, Plant, plant_parameters

__all__ = ["PlantSimulator", "SimulationDiverged", "SimulationRecord", "nonfinite_inputs",
           "divergence", "chatter"]


class SimulationDiverged(RuntimeError):
    """The simulation left the region where its results mean anything."""


@dataclass(frozen=True)
class SimulationRecord:
    """States after each tick of :meth:`PlantSimulator.run`.

    t_s (n+1,) s; x (n+1, plant.state_size); energy_j (n, 2) each agent's shaft energy per tick, J.
    """

    t_s: np.ndarray
    x: np.ndarray
    energy_j: np.ndarray


MAX_SWING_DEG = 80.0
MAX_TILT_DEG = 80.0
MAX_STRETCH_FRACTION = 0.05
MAX_SLACK_SWITCHES_PER_S = 20


def nonfinite_inputs(u: np.ndarray, wind: np.ndarray) -> str | None:
    """What is wrong with a tick's command and wind, or None when all are finite."""
    if math.isfinite(u.sum()) and math.isfinite(wind.sum()):
        return None
    both = np.concatenate([u, wind])
    bad = np.flatnonzero(~np.isfinite(both))
    names = [f"command {k}" if k < u.size else f"wind {k - u.size}" for k in bad]
    return f"{', '.join(names)} not finite ({both[bad].tolist()})"


def divergence(monitor, x_next: np.ndarray, cable_length_m: float, t_from_s: float, *,
               swing_limit_rad: float, tilt_cos: float, stretch_fraction: float
               ) -> str | None:  # fmt: skip
    """Why the tick that ends in ``x_next`` (its :data:`MONITOR_NAMES` values ``monitor``)
    left the region where the results mean anything, or None."""
    zeta, s1, s2, c1, c2, total = (float(v) for v in monitor[: len(MONITOR_NAMES)])
    if not math.isfinite(total):
        bad = np.flatnonzero(~np.isfinite(x_next))
        return (f"state not finite (entries {bad.tolist()[:6]}) after the tick from "
                f"t = {t_from_s:.3f} s")
    if abs(zeta) > swing_limit_rad:
        return (f"swing angle zeta = {math.degrees(zeta):.1f} deg, beyond "
                f"+-{math.degrees(swing_limit_rad):.0f} deg (the parametrisation ends at "
                "+-90 deg)")  # fmt: skip
    for i, c in ((1, c1), (2, c2)):
        if c < tilt_cos:
            return (f"vehicle {i} tilted {math.degrees(math.acos(max(-1.0, c))):.1f} deg, "
                    f"beyond {math.degrees(math.acos(tilt_cos)):.0f} deg")  # fmt: skip
    for i, s in ((1, s1), (2, s2)):
        if s > stretch_fraction * cable_length_m:
            return f"cable {i} stretched {s:.3f} m, beyond {stretch_fraction:.0%} of its length"
    return None


def chatter(switch_ticks: deque, tick: int, dt_s: float, max_switches: int) -> str | None:
    """Record a slack-taut switch at ``tick``; the complaint when the last second holds
    more than ``max_switches`` of them."""
    switch_ticks.append(tick)
    window = round(1.0 / dt_s)
    while switch_ticks and switch_ticks[0] <= tick - window:
        switch_ticks.popleft()
    if len(switch_ticks) > max_switches:
        return (f"slack-taut chatter: the cables switched {len(switch_ticks)} times in the "
                f"last second (limit {max_switches})")  # fmt: skip
    return None


class PlantSimulator:
    """The plant's tick, compiled and buffered. ``p`` defaults to the plant's parameters."""

    def __init__(
        self,
        plant: Plant,
        *,
        compiled: bool = True,
        p: np.ndarray | None = None,
        max_swing_deg: float = MAX_SWING_DEG,
        max_tilt_deg: float = MAX_TILT_DEG,
        max_stretch_fraction: float = MAX_STRETCH_FRACTION,
        max_slack_switches_per_s: int = MAX_SLACK_SWITCHES_PER_S,
    ) -> None:
        self.plant = plant
        if compiled:
            self.compile_info: CompiledFunction | None = compile_function(plant.tick)
            tick = self.compile_info.function
        else:
            self.compile_info = None
            tick = plant.tick
        self._call = BufferedCall(tick)
        self.x, self.u, self.wind, self.p, self.inflow = self._call.inputs
        self._x_next, self._energy, self._inflow_next, self._monitor = self._call.outputs
        self.p[:] = plant_parameters(plant.system) if p is None else p
        self.dt_s = plant.dt_s
        self._swing_limit = math.radians(max_swing_deg)
        self._tilt_cos = math.cos(math.radians(max_tilt_deg))
        self._stretch_limit = max_stretch_fraction
        self._max_switches = max_slack_switches_per_s
        self.reset(np.zeros_like(self.x))

    def reset(self, x0: np.ndarray, t0_s: float = 0.0, u0=None, wind_ned_m_s=None) -> None:
        """Start from state ``x0`` at ``t0_s``. The rotors' inflow is solved cold for x0 and
        the command ``u0`` (default: each rotor's own speed) in ``wind_ned_m_s``."""
        self.x[:] = x0
        if wind_ned_m_s is not None:
            self.wind[:] = wind_ned_m_s
        if u0 is None and self.plant.options.actuators == "rotors":
            u0 = np.concatenate([x0[self.plant.vehicle_slices(i)["rotor"]] for i in (1, 2)])
        u0 = np.zeros(self.u.size) if u0 is None else u0
        lam = self.plant.inflow(self.x, u0, self.wind, self.p)
        self.inflow[:] = np.asarray(lam).ravel()
        self.t_s = float(t0_s)
        self.ticks = 0
        self._taut = None
        self._switch_ticks: deque[int] = deque()

    def step(self, u: np.ndarray, wind_ned_m_s=None) -> np.ndarray:
        """Advance one tick with command ``u`` (held) and wind; returns the new state (a view
        of the simulator's buffer: copy it to keep it)."""
        self.u[:] = u
        if wind_ned_m_s is not None:
            self.wind[:] = wind_ned_m_s
        if not math.isfinite(self.u.sum() + self.wind.sum()):
            raise SimulationDiverged(f"t = {self.t_s:.3f} s: "
                                     f"{nonfinite_inputs(self.u, self.wind)}")
        self._call()
        self._check()
        self.x[:] = self._x_next
        self.inflow[:] = self._inflow_next
        self.ticks += 1
        self.t_s += self.dt_s
        return self.x

    @property
    def energy_j(self) -> np.ndarray:
        """Shaft energy of each agent during the last tick, J (2)."""
        return self._energy

    @property
    def monitor(self) -> dict[str, float]:
        """The last tick's monitored quantities (see :data:`plant.MONITOR_NAMES`)."""
        return dict(zip(MONITOR_NAMES, self._monitor.tolist(), strict=True))

    def _fail(self, why: str) -> None:
        raise SimulationDiverged(f"t = {self.t_s + self.dt_s:.3f} s: {why}")

    def _check(self) -> None:
        zeta, s1, s2, c1, c2, total = self._monitor.tolist()
        stretch_max = self._stretch_limit * self.p[1]
        if not (math.isfinite(total) and abs(zeta) <= self._swing_limit
                and min(c1, c2) >= self._tilt_cos and max(s1, s2) <= stretch_max):
            why = divergence(self._monitor, self._x_next, self.p[1], self.t_s,
                             swing_limit_rad=self._swing_limit, tilt_cos=self._tilt_cos,
                             stretch_fraction=self._stretch_limit)  # fmt: skip
            if why is not None:
                self._fail(why)
        taut = (s1 > 0, s2 > 0)
        if self._taut is not None and taut != self._taut:
            why = chatter(self._switch_ticks, self.ticks, self.dt_s, self._max_switches)
            if why is not None:
                self._fail(why)
        self._taut = taut

    def run(self, x0: np.ndarray, u_seq: np.ndarray, wind_seq: np.ndarray | None = None
            ) -> SimulationRecord:  # fmt: skip
        """Run len(u_seq) ticks from x0; u_seq (n, nu), wind_seq (n, 3) or None (still air)."""
        n = len(u_seq)
        wind = np.zeros((n, 3)) if wind_seq is None else np.asarray(wind_seq, float)
        self.reset(x0, u0=u_seq[0], wind_ned_m_s=wind[0])
        xs = np.empty((n + 1, self.x.size))
        energy = np.empty((n, 2))
        xs[0] = x0
        for k in range(n):
            xs[k + 1] = self.step(u_seq[k], wind[k])
            energy[k] = self._energy
        return SimulationRecord(np.arange(n + 1) * self.dt_s, xs, energy)
