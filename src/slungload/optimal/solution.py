"""What a transcription of a transfer problem returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Transcribed"]


@dataclass(frozen=True)
class Transcribed:
    """A solved transcription.

    Attributes
    ----------
    method : ``"multiple-shooting"`` or ``"trapezoidal-collocation"``
    t_f_s : the optimal final time T*, s
    t_nodes_s : node times (N+1,), s
    x_nodes : states at the nodes (N+1, 20)
    j_nodes : jerks (N, 6) held over each interval (shooting) or at the nodes (N+1, 6)
        linearly interpolated (collocation), NED m/s^3
    success : IPOPT's success flag; status : its return status; iterations; solve_s : s
    objective : the cost's value (T* plus the effort term), s
    """

    method: str
    t_f_s: float
    t_nodes_s: np.ndarray
    x_nodes: np.ndarray
    j_nodes: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_s: float
    objective: float
