"""The one registry of named flight-software plug-ins: estimators and payload controllers.

The scenario TOML (``estimation.estimator``, ``payload_control.controller``), the command
line (``--estimator``, ``--payload-controller``), comparisons and campaigns all select
parts by these names. Built in:

- estimators: ``fgdf`` (the paper's filter), ``kf`` (Kalman filter with process noise),
  ``ideal`` (the true swing t_d late; simulation only);
- payload controllers: ``pd`` (Eq. 47), ``mpc`` (:mod:`slungload.control.swing_mpc`:
  compiled, its solve on OSQP's embedded code), ``damper`` (a toy: Eq. 47's rate term
  reversed),
  ``shaper`` (:mod:`slungload.control.input_shaper`: a ZV / ZVD input shaper on the
  reference, no feedback), ``ocp`` (:mod:`slungload.optimal.controller`: the time-optimal
  transfer flown through the set-point generators, plain Python), ``nmpc``
  (:mod:`slungload.optimal.nmpc`: a nonlinear MPC on the point-mass model, real-time
  iteration, flown the same way; its ticks between solves compiled, each solve in
  Python).

Add your own with :func:`register` (a :class:`~slungload.core.plugin.Plugin` with a CasADi
component is compiled into the tick like the built-in ones; one with only a ``python``
factory runs in the stepped engine).
"""

from __future__ import annotations

from slungload.control.input_shaper import SHAPER_PLUGIN
from slungload.control.payload_damper import DAMPER_PLUGIN
from slungload.control.payload_pd import PD_PLUGIN
from slungload.control.swing_mpc import MPC_PLUGIN
from slungload.core.plugin import Plugin, PluginKind
from slungload.estimation.fgdf import FGDF_PLUGIN
from slungload.estimation.ideal import IDEAL_PLUGIN
from slungload.estimation.kalman import KALMAN_PLUGIN
from slungload.optimal.controller import OCP_PLUGIN
from slungload.optimal.nmpc import NMPC_PLUGIN
from slungload.params import ParameterError

__all__ = ["register", "lookup", "names"]

_REGISTRY: dict[PluginKind, dict[str, Plugin]] = {"estimator": {}, "payload_controller": {}}


def register(plugin: Plugin, *, replace: bool = False) -> Plugin:
    """Add ``plugin`` under its name and kind (``replace`` to overwrite an entry)."""
    table = _REGISTRY[plugin.kind]
    if plugin.name in table and not replace:
        raise ValueError(f"a {plugin.kind} named {plugin.name!r} is registered already")
    if plugin.component is None and plugin.python is None:
        raise ValueError(f"plug-in {plugin.name!r} has neither a component nor a python form")
    table[plugin.name] = plugin
    return plugin


def names(kind: PluginKind) -> tuple[str, ...]:
    """The names of ``kind`` registered now, in registration order (read at each call: a
    plug-in registered later is listed from then on)."""
    return tuple(_REGISTRY[kind])


def lookup(kind: PluginKind, name: str) -> Plugin:
    """The entry ``name`` of ``kind``; a ParameterError naming the choices otherwise."""
    try:
        return _REGISTRY[kind][name]
    except KeyError:
        label = kind.replace("_", " ")
        raise ParameterError(f"{label} = {name!r}: must be one of "
                             f"{', '.join(names(kind))}") from None


for _p in (FGDF_PLUGIN, KALMAN_PLUGIN, IDEAL_PLUGIN, PD_PLUGIN, MPC_PLUGIN, DAMPER_PLUGIN,
           SHAPER_PLUGIN, OCP_PLUGIN, NMPC_PLUGIN):
    register(_p)
