"""Cold build + linearisation time of the point-mass model, and one warm linearisation.

Each cold sample runs in a fresh Python process (so CasADi's derivation is not cached):
it times the imports, the symbolic build (K, U -> M, C mu, G, f, Jacobians, RK4) and the
first linearisation about the paper's Case 2 hover. Prints medians; ``--json`` prints one
JSON object. Target: cold build + linearise under 2 s on this machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

COLD = r"""
import time, json
t0 = time.perf_counter()
from slungload.model.linear import linearize
from slungload.model.pointmass import pointmass_model
from slungload.params import PointMassParams
t1 = time.perf_counter()
pointmass_model()
t2 = time.perf_counter()
linearize(PointMassParams(payload_mass_kg=99.76))
t3 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "build_s": t2 - t1, "first_linearize_s": t3 - t2}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    cold = []
    for _ in range(args.repeats):
        out = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True,
                             check=True).stdout
        cold.append(json.loads(out))

    from slungload.model.linear import linearize
    from slungload.params import PointMassParams

    params = PointMassParams(payload_mass_kg=99.76)
    linearize(params)
    warm = []
    for _ in range(200):
        t = time.perf_counter()
        linearize(params)
        warm.append(time.perf_counter() - t)

    def med(key):
        return statistics.median(c[key] for c in cold)

    result = {
        "import_s": med("import_s"),
        "build_s": med("build_s"),
        "first_linearize_s": med("first_linearize_s"),
        "cold_build_and_linearize_s": statistics.median(
            c["build_s"] + c["first_linearize_s"] for c in cold),
        "warm_linearize_ms": 1e3 * statistics.median(warm),
        "repeats": args.repeats,
        "target_cold_s": 2.0,
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"imports (numpy, scipy, casadi, pydantic): {result['import_s']:.3f} s (median)")
    print(f"symbolic build:                           {result['build_s']:.3f} s")
    print(f"first linearisation:                      {result['first_linearize_s']:.3f} s")
    print(f"cold build + linearise:                   {result['cold_build_and_linearize_s']:.3f}"
          f" s (target < {result['target_cold_s']} s)")
    print(f"one linearisation once built:             {result['warm_linearize_ms']:.3f} ms")


if __name__ == "__main__":
    main()
