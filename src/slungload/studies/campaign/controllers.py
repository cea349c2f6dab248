"""The controller axis of a campaign: how each run's payload control is set up.

A campaign's ``controllers`` are names: the campaign's own (:data:`CONTROLLERS`: ``off``,
``feedforward``, ``scenario``, ``mpc-transport`` and any a user registers with
:func:`register_controller`) or a payload controller of :mod:`slungload.sim.registry`
(``pd``, ``mpc``, ``shaper``, ``damper``, ...), which :func:`controller` turns into a
:class:`Controller` by its name (each sets itself up on the worker at the start of its
run: its plug-in's ``prepare``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from slungload.params import ParameterError
from slungload.sim.scenario import Scenario

__all__ = ["CONTROLLERS", "Controller", "controller", "controller_names", "register_controller"]


@dataclass(frozen=True)
class Controller:
    """One value of the controller axis: how a run's payload control is set up.

    ``payload_control`` (None: as the scenario says), ``pc_law`` (None: the payload
    controller's own, :func:`~slungload.sim.runner.run_scenario`) and
    ``payload_controller`` (a name in :mod:`slungload.sim.registry`; None: the
    scenario's) go to
    :func:`~slungload.sim.runner.run_scenario`; ``options``, if given, is called with the
    run's scenario and returns further keywords for it (e.g. ``{"payload_controller":
    MyPlugin(scenario)}`` for an unregistered plug-in object). A controller is sent to the
    workers with each run, so ``options`` must be picklable (a module-level function, or
    anything cloudpickle can ship).
    """

    name: str
    payload_control: bool | None
    pc_law: str | None = None
    description: str = ""
    options: Callable[[Scenario], Mapping[str, Any]] | None = None
    payload_controller: str | None = None

    def run_kwargs(self, scenario: Scenario) -> dict[str, Any]:
        """Keywords for run_scenario (payload_control, pc_law, the payload controller and
        the options')."""
        kwargs: dict[str, Any] = {"payload_control": self.payload_control,
                                  "pc_law": self.pc_law}  # fmt: skip
        if self.payload_controller is not None:
            kwargs["payload_controller"] = self.payload_controller
        if self.options is not None:
            kwargs.update(self.options(scenario))
        return kwargs


CONTROLLERS: dict[str, Controller] = {}
"""The campaign's own controller names (:func:`register_controller`): ``off``,
``feedforward`` (PD through the set-point generator), ``scenario``, ``mpc-transport``
(the long-horizon MPC planning the transfer). Every payload
controller of :mod:`slungload.sim.registry` (``pd``, ``mpc``, ``damper``, ...) is a
controller too, by its name (:func:`controller`)."""


def register_controller(controller: Controller, *, replace: bool = False) -> Controller:
    """Add ``controller`` to :data:`CONTROLLERS` so campaigns can name it.

    A name is letters, digits, ``_`` and ``-``; registering a taken name needs
    ``replace=True``. Register at import time of the module that defines the controller
    and import that module before loading the campaign.
    """
    import re

    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", controller.name or ""):
        raise ParameterError(f"Controller.name = {controller.name!r}: must be letters, "
                             "digits, _ and -, starting with a letter")  # fmt: skip
    if controller.name in controller_names() and not replace:
        raise ParameterError(f"Controller.name = {controller.name!r}: already registered "
                             "(pass replace=True)")  # fmt: skip
    CONTROLLERS[controller.name] = controller
    return controller


def controller_names() -> tuple[str, ...]:
    """Every name the controller axis takes: :data:`CONTROLLERS` and the registry's
    payload controllers."""
    from slungload.sim.registry import names

    return (*CONTROLLERS, *(n for n in names("payload_controller") if n not in CONTROLLERS))


def controller(name: str) -> Controller:
    """The controller ``name`` (:func:`controller_names`)."""
    from slungload.sim.registry import lookup, names

    if name in CONTROLLERS:
        return CONTROLLERS[name]
    if name in names("payload_controller"):
        return Controller(name, True, None, description=lookup("payload_controller",
                          name).description, payload_controller=name)  # fmt: skip
    raise ParameterError(f"controller = {name!r}: must be one of {', '.join(controller_names())}")


register_controller(Controller("off", False, description="payload control off"))
register_controller(Controller("feedforward", True, "feedforward",
                               description="Eq. 47 fed through the set-point generator "
                               "(pc_law 'feedforward')", payload_controller="pd"))  # fmt: skip
register_controller(Controller("scenario", None, description="payload control as the "
                               "scenario's payload_control says"))  # fmt: skip


def _mpc_transport(_scenario) -> dict:
    from slungload.control.swing_mpc import TRANSPORT_PLUGIN

    return {"payload_controller": TRANSPORT_PLUGIN}


register_controller(Controller("mpc-transport", True, "feedforward",
                               description="the long-horizon MPC planning the transfer "
                               "(mpc.mode 'transport', pc_law 'feedforward')",
                               options=_mpc_transport))  # fmt: skip
