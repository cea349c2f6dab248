"""The columns of a campaign's runs table (one row per run).

Identity columns first (:data:`ID_COLUMNS`), then one column per varied parameter (named
by the campaign), then the results (:data:`RESULT_COLUMNS`: the run's indicators, what
the payload and the wind were, the wall time in s). A parameter column may not take a
reserved name (:data:`RESERVED`).
"""

from __future__ import annotations

__all__ = ["ID_COLUMNS", "INDICATOR_COLUMNS", "METRICS", "RESERVED", "RESULT_COLUMNS"]

METRICS = ("t_m_s", "t_m_window_start_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ",
           "zeta_rms_error_deg", "R_measured_rad2", "peak_tension_n", "zeta_max_deg",
           "tilt_max_deg", "mass_estimate_kg", "mass_error_kg", "mass_error_pct",
           "mass_paper_error_pct", "mass_pair_error_pct")  # fmt: skip
"""The numeric result columns summarised and plotted."""

INDICATOR_COLUMNS = ("t_m_s", "t_m_window_start_s", "t_m_window_end_s", "I_zeta_deg_s",
                     "zeta_av_deg", "E_prop_kJ", "zeta_rms_error_deg", "R_measured_rad2",
                     "peak_tension_n")  # fmt: skip
"""The run's indicators (``RunResult.indicators``) copied into the table."""

ID_COLUMNS = ("run_id", "index", "point", "replicate", "controller", "seed", "status", "error")
"""What identifies a run and how it ended (``status``: ok, failed or lost)."""

RESULT_COLUMNS = (*INDICATOR_COLUMNS, "completed", "zeta_max_deg", "tilt_max_deg",
                  "mass_estimate_kg",
                  "mass_error_kg", "mass_error_pct", "payload_mass_kg",
                  "feedforward_payload_kg", "wind_speed_m_s", "mass_estimate_sd_kg",
                  "mass_paper_kg", "mass_pair_kg", "mass_paper_error_pct", "mass_pair_error_pct",
                  "wind_direction_deg", "wall_s")  # fmt: skip
"""The result columns, after the parameter columns. ``mass_estimate_*`` is the
scenario's ``estimation.mass_method``; ``mass_paper_*`` and ``mass_pair_*`` are both
methods side by side (every run computes both); ``wind_direction_deg`` is where the air
moves to, clockwise from north (deg)."""

RESERVED = frozenset(ID_COLUMNS + RESULT_COLUMNS)
"""Column names a varied parameter cannot take."""
