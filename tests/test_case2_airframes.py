"""Case 2 flown by resized hexarotors and quadrotors (examples/airframes): the same
payload task completes with payload control off and on, PC cuts t_m, and the rotor
count reaches the plant."""

import pytest

from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(("name", "rotors"), [("case2-hexa", 6), ("case2-quad", 4)])
def test_case2_variant_completes(name, rotors):
    sc = load_scenario(f"examples/airframes/{name}.toml")
    assert sc.system.rotor.rotor_count == rotors
    off, on = (run_scenario(sc, payload_control=pc) for pc in (False, True))
    assert off.indicators.completed and on.indicators.completed
    assert on.indicators.t_m_s < off.indicators.t_m_s
    assert on.indicators.I_zeta_deg_s < off.indicators.I_zeta_deg_s
