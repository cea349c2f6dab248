"""Optimal control on the point-mass model: the time-optimal swing-free transfer.

- :mod:`~slungload.optimal.model`: the 7-DOF model driven by the vehicles' accelerations
  (states) and jerks (inputs);
- :mod:`~slungload.optimal.limits`: the vehicles' limits under their PX4 names;
- :mod:`~slungload.optimal.problem`: the transfer problem and its path constraints;
- :mod:`~slungload.optimal.guess`: the S-curve initial guess;
- :mod:`~slungload.optimal.shooting`: direct multiple shooting on IPOPT (the bound);
- :mod:`~slungload.optimal.collocation`: trapezoidal collocation (the independent check);
- :mod:`~slungload.optimal.resimulate`: the optimal jerks flown again finely, constraints
  judged there;
- :mod:`~slungload.optimal.bound`: :func:`transfer_bound`, :class:`TransferBound`, sweeps;
- :mod:`~slungload.analysis.transfer_report`: its JSON, npz and figures;
- :mod:`~slungload.optimal.controller`: the ``ocp`` payload controller.
"""

from slungload.optimal.bound import TransferBound, sweep, transfer_bound

__all__ = ["TransferBound", "transfer_bound", "sweep"]
