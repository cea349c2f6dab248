"""The toy payload controller (``damper``: Eq. 47's rate term with the damping sign)."""

import numpy as np

from slungload.control.payload_damper import damper_component
from slungload.core.component import Stepper
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario


def test_commands_minus_k_d_zeta_dot_along_x_h():
    comp = damper_component()
    st = Stepper(comp, {"k_d": 2.0})
    zeros = {n: np.zeros(comp.inputs.width(n)) for n in comp.inputs.names}
    out = st.step(**(zeros | {"x_hat_1": [0.3, 0.1], "r1_1": [0, 5, -20], "r2_1": [0, -5, -20],
                              "x_hat_2": [0.0, -0.05], "r2_2": [0, -5, -20],
                              "r1_2": [0, 5, -20]}))
    # x_H = [r_y1 - r_y2, r_x2 - r_x1, 0] / beta = [1, 0, 0]; zeta itself is ignored
    np.testing.assert_allclose(out["a_pc_1"], [-0.2, 0, 0], atol=1e-15)
    np.testing.assert_allclose(out["a_pc_2"], [0.1, 0, 0], atol=1e-15)


def test_it_damps_the_case2_swing():
    """Compiled into the tick, selected by name: less swing and a shorter manoeuvre than
    without payload control (the linear analysis says the reversed k_d term damps)."""
    sc = load_scenario("case2")
    off = run_scenario(sc, False).indicators
    damper = run_scenario(sc, True, payload_controller="damper")
    assert damper.summary["engine"] == "compiled"
    ind = damper.indicators
    assert ind.completed and ind.t_m_s < 0.8 * off.t_m_s
    assert ind.I_zeta_deg_s < 0.85 * off.I_zeta_deg_s
