"""The worked example of docs/extending.md runs as written: a user's estimator, defined
once as a component, registered by name, compiled into the tick and stepped."""

import re
from pathlib import Path

import numpy as np
import pytest

from slungload.core.component import Stepper
from slungload.sim import registry
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


@pytest.fixture(scope="module")
def alpha_beta():
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    namespace: dict = {}
    exec(compile(code, str(DOC), "exec"), namespace)  # noqa: S102 - our own documentation
    yield namespace
    registry._REGISTRY["estimator"].pop("alpha_beta", None)


def test_the_documented_component_is_an_alpha_beta_tracker(alpha_beta):
    """On a noiseless ramp zeta = 0.01 t the tracker converges to the ramp and its rate."""
    comp = alpha_beta["alpha_beta_component"]()
    stepper = Stepper(comp, {"alpha": 0.05, "beta": 0.002, "dt": 0.01})
    zeros = {n: np.zeros(comp.inputs.width(n)) for n in comp.inputs.names}
    for k in range(20000):
        out = stepper.step(**(zeros | {"z_rad": [0.01 * k * 0.01]}))
    assert out["x_hat"][1] == pytest.approx(0.01, rel=1e-6)
    assert out["x_hat"][0] == pytest.approx(0.01 * 19999 * 0.01, abs=1e-3)


def test_the_documented_estimator_runs_by_name_in_both_engines(alpha_beta):
    sc = load_scenario("case2")
    a = run_scenario(sc, False, duration_s=20.0, estimator="alpha_beta")
    b = run_scenario(sc, False, duration_s=20.0, estimator="alpha_beta", engine="stepped")
    assert a.summary["estimator"] == "alpha_beta" and a.summary["engine"] == "compiled"
    assert np.array_equal(a.series["zeta_hat_rad"], b.series["zeta_hat_rad"])
    # it tracks the swing: error well below the swing itself after the transient
    t, z, zh = a.series["t_s"], a.series["zeta_rad"], a.series["zeta_hat_rad"]
    late = t > 5
    assert np.sqrt(np.mean((zh[late] - z[late]) ** 2)) < 0.3 * np.sqrt(np.mean(z[late] ** 2))
