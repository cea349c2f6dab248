"""Print every parameter name a PX4-Autopilot source tree defines, one a line, sorted.

Usage: ``python tools/px4_parameter_names.py PX4_GIT_DIR COMMIT > names.txt`` (read with
git, no checkout needed; needs PyYAML). The names are: every ``PARAM_DEFINE_INT32/FLOAT``
in ``src/``; every name of the ``parameters:`` tables of the YAML files under ``src/``
(``${i}`` expanded over ``num_instances`` from ``instance_start``); the serial ports'
``*_CONFIG`` and ``SER_<port>_BAUD``; the actuator outputs' ``<prefix>_FUNCn``, ``_DISn``,
``_MINn``, ``_MAXn``, ``_CENTn``, ``_FAILn`` (n = 1..16), ``_REV`` and ``_TIMn``. The
packaged list (``src/slungload/data/px4/parameter_names.txt``) is this output joined with
the names of the tree's generated ``docs/en/advanced_config/parameter_reference.md``.
"""

from __future__ import annotations

import re
import subprocess
import sys

import yaml

MAX_CHANNELS = 16  # outputs per actuator-output group on the largest boards
SERIAL_TAGS = ("EXT2", "URT6", "TEL1", "TEL2", "TEL3", "TEL4", "GPS1", "GPS2", "GPS3", "RC",
               "WIFI")  # fmt: skip
DEFINE = re.compile(rb"PARAM_DEFINE_(?:INT32|FLOAT)\s*\(\s*([A-Z0-9_]+)\s*,")


def blobs(repo: str, rev: str, paths: list[str]) -> dict[str, bytes]:
    """The contents of ``paths`` at ``rev`` (one ``git cat-file --batch``)."""
    proc = subprocess.run(["git", "-C", repo, "cat-file", "--batch"], check=True,
                          input="".join(f"{rev}:{p}\n" for p in paths).encode(),
                          capture_output=True)  # fmt: skip
    data, out, i = proc.stdout, {}, 0
    for path in paths:
        nl = data.index(b"\n", i)
        header = data[i:nl].split()
        if header[-1] == b"missing":
            i = nl + 1
            continue
        size = int(header[2])
        out[path] = data[nl + 1 : nl + 1 + size]
        i = nl + 1 + size + 1
    return out


def expand(name: str, count: int, start: int) -> set[str]:
    return {name.replace("${i}", str(k + start)) for k in range(count)}


def yaml_names(cfg: dict) -> set[str]:
    """The names one YAML parameter file defines."""
    names: set[str] = set()
    for group in cfg.get("parameters") or []:
        for name, defs in (group.get("definitions") or {}).items():
            for d in defs if isinstance(defs, list) else [defs]:
                names |= expand(name, d.get("num_instances", 1), d.get("instance_start", 0))
    for sc in cfg.get("serial_config") or []:
        names |= expand(sc["port_config_param"]["name"], sc.get("num_instances", 1),
                        sc.get("instance_start", 0))  # fmt: skip
    for g in (cfg.get("actuator_output") or {}).get("output_groups", []):
        prefix = g["param_prefix"]
        prefixes = ["PWM_MAIN", "PWM_AUX"] if prefix == "${PWM_MAIN_OR_AUX}" else [prefix]
        n, s = g.get("num_channels", MAX_CHANNELS), g.get("instance_start", 1)
        std = g.get("standard_params", {})
        suffixes = ["FUNC"] + [sfx for key, sfx in (("disarmed", "DIS"), ("min", "MIN"),
                                                     ("max", "MAX"), ("center", "CENT"),
                                                     ("failsafe", "FAIL")) if key in std]
        for pre in prefixes:
            names |= {f"{pre}_{sfx}{k}" for sfx in suffixes for k in range(s, s + n)}
            names.add(f"{pre}_REV")
            if "pwm_timer_param" in g:
                names |= {f"{pre}_TIM{k}" for k in range(MAX_CHANNELS)}
    return names


def main(repo: str, rev: str) -> None:
    files = subprocess.run(["git", "-C", repo, "ls-tree", "-r", "--name-only", rev],
                           check=True, capture_output=True, text=True).stdout.split("\n")
    sources = [f for f in files if f.endswith((".c", ".cpp", ".h", ".hpp"))
               and not f.startswith(("Tools/", "platforms/nuttx/NuttX/"))]  # fmt: skip
    names = {f"SER_{t}_BAUD" for t in SERIAL_TAGS}
    for text in blobs(repo, rev, sources).values():
        if b"PARAM_DEFINE_" in text:
            names |= {m.decode() for m in DEFINE.findall(text)}
    configs = [f for f in files if f.startswith("src/") and f.endswith((".yaml", ".yml"))]
    for text in blobs(repo, rev, configs).values():
        try:
            cfg = yaml.safe_load(text)
        except yaml.YAMLError:
            continue
        if isinstance(cfg, dict):
            names |= yaml_names(cfg)
    print("\n".join(sorted(names)))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
