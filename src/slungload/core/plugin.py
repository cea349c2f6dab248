"""A named, registrable flight-software part: its compiled form, its Python form, or both.

The scenario TOML, the command line, comparisons and campaigns select estimators and
payload controllers by name from one registry (:mod:`slungload.sim.registry`); each entry
is a :class:`Plugin`. ``component`` builds the CasADi
:class:`~slungload.core.component.Component` (then the part is compiled into the tick);
``parameters`` and ``initial_state`` fill its parameter and state vectors from the run's
context; ``python`` makes a plain-Python object (``reset(context)``, ``step(inputs)``)
for the stepped engine, where a part has no CasADi form or the user wants one.

``prepare`` (None for most) is the part's own set-up for a run: called once by the
runner, after the run's context is made and before anything reads the part, with that
context (the scenario, its on-board model ``context.onboard``, the cascade gains, the PC
law, and ``context.closed_loop``: the flight software's tick linearised at the on-board
model); what it returns is ``context.preparation(kind)`` for ``parameters``,
``initial_state``, ``python`` and ``reference_shaping``. The input shaper tunes itself
there, the MPC builds its prediction model; nobody else needs to know. ``pc_law`` (None:
``"paper"``) gives the payload-control law the part flies when the run does not name one
(``fn(scenario) -> "paper" | "feedforward"``; the MPC's transport mode needs
``"feedforward"``).
``periodic`` (None for most) makes, for a run, the Python part of a compiled component
that runs only every so many ticks (the MPC's solve): an object with ``every_ticks``,
``reset(context)`` and ``solve_at(k, inputs, state) -> state updates``; both engines call
it at ticks k = 0, every_ticks, ... before the component's stage, with the stage's inputs
and the component's state (1-D float64 arrays in the component's input and state
layouts, read only), and write what it returns (a dict by state field) into that state.
``reference_shaping`` (payload controllers only; None for most) gives the parameters of
the shaped reference the run flies instead of r_r(t) (an input shaper's impulses,
:func:`slungload.control.input_shaper.shaping_parameters`), while payload control is on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from slungload.core.component import Component

__all__ = ["Plugin", "PluginKind"]

PluginKind = Literal["estimator", "payload_controller"]


def _nothing(_context) -> dict:
    return {}


@dataclass(frozen=True)
class Plugin:
    """One registry entry (see the module docstring)."""

    name: str
    kind: PluginKind
    description: str
    component: Callable[[], Component] | None = None
    parameters: Callable[[object], dict] = _nothing
    initial_state: Callable[[object], dict] = _nothing
    python: Callable[[object], object] | None = None
    reference_shaping: Callable[[object], dict] | None = None
    prepare: Callable[[object], object] | None = None
    pc_law: Callable[[object], str] | None = None
    periodic: Callable[[object], object] | None = None

    @property
    def compiled(self) -> bool:
        """Whether the part has a CasADi form (it can run in the compiled engine)."""
        return self.component is not None
