"""One definition of an on-board component: a CasADi step function with named vectors.

A :class:`Component` is ``step(state, inputs, params) -> (state_next, outputs)``, a CasADi
SX Function whose four vectors have :class:`~slungload.core.layout.Layout` s. Its
parameters are symbols, so one build (and one compiled library) serves every scenario.
The closed-loop tick composes components symbolically (:meth:`Component.apply`); users
step one from Python with :class:`Stepper`, a thin NumPy wrapper.

Write a component with :meth:`Component.define`: the body receives dicts of SX symbols
(state, inputs, params) and returns two dicts (the next state and the outputs)::

    lowpass = Component.define(
        "lowpass", state=Layout.of(("y", 1)), inputs=Layout.of(("u", 1)),
        outputs=Layout.of(("y", 1)), params=Layout.of(("gain", 1)),
        body=lambda s, u, p: ({"y": s["y"] + p["gain"] * (u["u"] - s["y"])},
                              {"y": s["y"]}))
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.core.codegen import BufferedCall
from slungload.core.layout import Layout

__all__ = ["Component", "Stepper", "stack"]


def stack(layout: Layout, values: Mapping[str, object]):
    """The SX column of ``values`` in ``layout``'s order (every field must be given)."""
    missing = [n for n in layout.names if n not in values]
    if missing:
        raise KeyError(f"missing fields {missing} (layout {layout.names})")
    extra = sorted(set(values) - set(layout.names))
    if extra:
        raise KeyError(f"unknown fields {extra} (layout {layout.names})")
    parts = []
    for name, size in layout.fields:
        v = ca.SX(values[name]) if not isinstance(values[name], ca.SX) else values[name]
        if v.numel() != size:
            raise ValueError(f"field {name!r}: {v.numel()} entries for a field of {size}")
        parts.append(ca.vec(v))
    return ca.vertcat(*parts) if parts else ca.SX(0, 1)


@dataclass(frozen=True, eq=False)
class Component:
    """A named step function ``function(state, inputs, params) -> (state_next, outputs)``.

    ``state``, ``inputs``, ``outputs``, ``params`` are the layouts of the four vectors
    (units and frames are in the defining module's docstring). ``function`` is SX.
    """

    name: str
    state: Layout
    inputs: Layout
    outputs: Layout
    params: Layout
    function: ca.Function

    @classmethod
    def define(cls, name: str, *, state: Layout, inputs: Layout, outputs: Layout,
               params: Layout, body: Callable) -> Component:  # fmt: skip
        """Build the SX step function from ``body(state, inputs, params) -> (state_next,
        outputs)``, each a dict of SX expressions keyed by the layouts' field names."""
        s = ca.SX.sym("state", state.size)
        u = ca.SX.sym("inputs", inputs.size)
        p = ca.SX.sym("params", params.size)
        s_next, y = body(state.split(s), inputs.split(u), params.split(p))
        fn = ca.Function(name, [s, u, p], [stack(state, s_next), stack(outputs, y)],
                         ["state", "inputs", "params"], ["state_next", "outputs"])  # fmt: skip
        return cls(name, state, inputs, outputs, params, fn)

    def apply(self, state, inputs: Mapping[str, object], params):
        """Symbolic call for composition: ``state`` and ``params`` are SX columns in this
        component's layouts, ``inputs`` a dict; returns (state_next column, outputs dict)."""
        s_next, y = self.function(state, stack(self.inputs, inputs), params)
        return s_next, self.outputs.split(y)


class Stepper:
    """Step a :class:`Component` from Python: ``reset(state)``, then ``step(**inputs)`` once
    per tick returns the outputs as a dict of arrays; ``state`` holds the current state.

    ``params`` is a dict (every field of ``component.params``) or a packed vector. The
    function is evaluated through :class:`~slungload.core.codegen.BufferedCall`
    (uncompiled unless ``function`` is given, e.g. a compiled copy).
    """

    def __init__(self, component: Component, params, state=None, *,
                 function: ca.Function | None = None) -> None:  # fmt: skip
        self.component = component
        self._call = BufferedCall(function or component.function)
        s_in, u_in, p_in = self._call.inputs
        p_in[:] = (component.params.pack(params) if isinstance(params, Mapping)
                   else np.asarray(params, float).ravel())  # fmt: skip
        self._s, self._u = s_in, u_in
        self._initial = np.zeros(component.state.size) if state is None else state
        self.reset(self._initial)

    def reset(self, state=None) -> None:
        """Back to ``state`` (a dict or vector; default the constructor's)."""
        state = self._initial if state is None else state
        self._s[:] = (self.component.state.pack(state) if isinstance(state, Mapping)
                      else np.asarray(state, float).ravel())  # fmt: skip

    @property
    def state(self) -> dict[str, np.ndarray]:
        return {k: v.copy() for k, v in self.component.state.split(self._s).items()}

    def step(self, **inputs) -> dict[str, np.ndarray]:
        self._u[:] = self.component.inputs.pack(inputs)
        self._call()
        s_next, y = self._call.outputs
        self._s[:] = s_next
        return {k: v.copy() for k, v in self.component.outputs.split(y).items()}
