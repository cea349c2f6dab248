"""Names of the parameters a PX4-Autopilot source tree defines (read with git from a mirror)."""
import re, subprocess, sys, yaml

repo, rev = sys.argv[1], sys.argv[2]
def git(*a):
    return subprocess.run(["git", "-C", repo, *a], capture_output=True, check=True).stdout
files = git("ls-tree", "-r", "--name-only", rev).decode().split("\n")
names = set()
define = re.compile(rb"PARAM_DEFINE_(?:INT32|FLOAT)\s*\(\s*([A-Z0-9_]+)\s*,")
src = [f for f in files if re.search(r"\.(c|cpp|h|hpp)$", f) and not f.startswith(("Tools/", "platforms/nuttx/NuttX/"))]
# read many blobs at once
def blobs(paths):
    out = {}
    p = subprocess.Popen(["git", "-C", repo, "cat-file", "--batch"], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    data, _ = p.communicate("".join(f"{rev}:{x}\n" for x in paths).encode())
    i = 0
    for path in paths:
        nl = data.index(b"\n", i); header = data[i:nl].split()
        if header[-1] == b"missing":
            i = nl + 1; continue
        size = int(header[2]); out[path] = data[nl+1:nl+1+size]; i = nl + 1 + size + 1
    return out
for path, text in blobs(src).items():
    if b"PARAM_DEFINE_" in text:
        names.update(m.decode() for m in define.findall(text))
c_names = set(names)
MAX_CH = 16  # outputs per actuator-output group (PWM_MAIN/AUX go up to 16 on any board)
TAGS = ["EXT2", "URT6", "TEL1", "TEL2", "TEL3", "TEL4", "GPS1", "GPS2", "GPS3", "RC", "WIFI"]
names.update(f"SER_{t}_BAUD" for t in TAGS)
for path, text in blobs([f for f in files if f.endswith((".yaml", ".yml")) and f.startswith("src/")]).items():
    if b"definitions" not in text and b"serial_config" not in text and b"actuator_output" not in text:
        continue
    try:
        cfg = yaml.safe_load(text)
    except yaml.YAMLError:
        continue
    if not isinstance(cfg, dict):
        continue
    for group in cfg.get("parameters", []) or []:
        for name, defs in (group.get("definitions") or {}).items():
            for d in defs if isinstance(defs, list) else [defs]:
                n, s = d.get("num_instances", 1), d.get("instance_start", 0)
                names.update(name.replace("${i}", str(i + s)) for i in range(n))
    for sc in cfg.get("serial_config", []) or []:
        p = sc["port_config_param"]["name"]
        n, s = sc.get("num_instances", 1), sc.get("instance_start", 0)
        names.update(p.replace("${i}", str(i + s)) for i in range(n))
    ao = cfg.get("actuator_output")
    if ao:
        prefixes = []
        for g in ao.get("output_groups", []):
            pre = g["param_prefix"]
            pre_list = ["PWM_MAIN", "PWM_AUX"] if pre == "${PWM_MAIN_OR_AUX}" else [pre]
            n = g.get("num_channels", MAX_CH); s = g.get("instance_start", 1)
            suffixes = ["FUNC"] + [sfx for key, sfx in (("disarmed", "DIS"), ("min", "MIN"), ("max", "MAX"), ("center", "CENT"), ("failsafe", "FAIL")) if key in g.get("standard_params", {})]
            for pr in pre_list:
                names.update(f"{pr}_{sfx}{i}" for sfx in suffixes for i in range(s, s + n))
                names.add(f"{pr}_REV")
                if "pwm_timer_param" in g:
                    names.update(f"{pr}_TIM{k}" for k in range(MAX_CH))
            for sub in g.get("group_label", []) or []:
                pass
print(f"{len(c_names)} from PARAM_DEFINE, {len(names)} in all", file=sys.stderr)
for n in sorted(names):
    print(n)
