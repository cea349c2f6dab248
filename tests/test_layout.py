"""The package layout's house rules, read from the source with ``ast`` (nothing imported).

- no import cycles between slungload modules (every import counts, also those inside
  functions; only ``if TYPE_CHECKING:`` blocks are left out);
- ``onboard``, ``sim``, ``model``, ``estimation``, ``control`` and ``core`` import nothing
  from ``analysis``, ``studies`` or the command line;
- ``analysis`` imports nothing from ``studies``; of the rest, only ``cli`` imports
  ``studies`` (tests and benchmarks may);
- the folders are layered: ``core``; ``model`` (may import ``core``); ``estimation`` and
  ``control`` (``model``, ``core``); ``sim``; ``onboard`` (the on-board C export, up to
  ``sim``); ``analysis``; ``studies``, each importing only the folders before it, but
  ``onboard``, which only the command line imports; the top-level modules (``params``,
  ``limits``, ...) import no folder, but ``cli`` (and ``__main__``);
- the campaign package's modules import only those its docstring lists above them, and
  its ``__init__`` exports the public API without importing it (the CLI stays light).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import slungload

ROOT = Path(slungload.__file__).resolve().parent
LOWER = ("onboard", "sim", "model", "estimation", "control", "core")
LAYERS = {
    "core": (),
    "model": ("core",),
    "estimation": ("core", "model"),
    "control": ("core", "model"),
    "optimal": ("core", "model", "estimation", "control"),
    "sim": ("core", "model", "estimation", "control", "optimal"),
    "onboard": ("core", "model", "estimation", "control", "optimal", "sim"),
    "analysis": ("core", "model", "estimation", "control", "optimal", "sim"),
    "studies": ("core", "model", "estimation", "control", "optimal", "sim", "analysis"),
}
"""Each folder of the package and the folders it may import."""


def _modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (a package by its own name)."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = ["slungload", *path.relative_to(ROOT).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _type_checking(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _import_nodes(node: ast.AST):
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _type_checking(child):
            yield from (n for c in child.orelse for n in _import_nodes_of(c))
            continue
        yield from _import_nodes_of(child)


def _import_nodes_of(node: ast.AST):
    if isinstance(node, ast.Import | ast.ImportFrom):
        yield node
    yield from _import_nodes(node)


def _known(name: str) -> str | None:
    """The slungload module ``name`` is, or is in (None outside the package)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str) -> set[str]:
    """The slungload modules ``module`` imports, anywhere in its source."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in _import_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([node.module] if node.module else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                       for a in node.names]  # fmt: skip
        out.update(t for t in map(_known, targets) if t is not None and t != module)
    return out


GRAPH = {m: imports(m) for m in MODULES}


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _a_cycle(component: list[str]) -> list[str]:
    """One import cycle through the component's first module (for the message)."""
    start = component[0]
    path, seen = [start], {start}
    while True:
        nxt = sorted(w for w in GRAPH[path[-1]] if w in component)
        back = [w for w in nxt if w == start]
        if back and len(path) > 1:
            return [*path, start]
        step = next((w for w in nxt if w not in seen), None)
        if step is None:
            return path
        path.append(step)
        seen.add(step)


def test_the_scan_sees_the_package():
    assert {"slungload.cli", "slungload.sim.runner", "slungload.studies.campaign.run",
            "slungload.analysis.closed_loop"} <= set(MODULES)  # fmt: skip
    assert "slungload.studies.campaign.spec" in GRAPH["slungload.studies.campaign.run"]
    assert "slungload.studies.campaign.command" in GRAPH["slungload.cli"]
    # imports inside functions count, relative ones too
    assert "slungload.studies.campaign.plots" in GRAPH["slungload.studies.campaign.run"]
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]


def test_no_import_cycles():
    found = _cycles(GRAPH)
    assert not found, "import cycles: " + "; ".join(" -> ".join(_a_cycle(c)) for c in found)


@pytest.mark.parametrize("layer", LOWER)
def test_lower_layers_import_no_analysis_studies_or_cli(layer):
    bad = {m: sorted(t for t in GRAPH[m] if _in(t, "slungload.analysis")
                     or _in(t, "slungload.studies") or t == "slungload.cli")
           for m in GRAPH if _in(m, f"slungload.{layer}")}  # fmt: skip
    assert not {m: t for m, t in bad.items() if t}


def test_analysis_does_not_import_studies():
    bad = {m: sorted(t for t in GRAPH[m] if _in(t, "slungload.studies"))
           for m in GRAPH if _in(m, "slungload.analysis")}  # fmt: skip
    assert not {m: t for m, t in bad.items() if t}


def test_only_the_cli_imports_studies():
    users = {m for m in GRAPH if not _in(m, "slungload.studies")
             and any(_in(t, "slungload.studies") for t in GRAPH[m])}  # fmt: skip
    assert users == {"slungload.cli"}


def _folder(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_every_module_is_in_a_known_folder():
    folders = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()}
    assert folders == set(LAYERS)


@pytest.mark.parametrize("folder", LAYERS)
def test_folders_import_only_the_folders_below_them(folder):
    allowed = {folder, *LAYERS[folder]}
    bad = {m: sorted(t for t in GRAPH[m] if _folder(t) not in (None, *allowed))
           for m in GRAPH if _folder(m) == folder}  # fmt: skip
    assert not {m: t for m, t in bad.items() if t}


def test_top_level_modules_import_no_folder_but_the_cli():
    bad = {m: sorted(t for t in GRAPH[m] if _folder(t) is not None)
           for m in GRAPH if _folder(m) is None
           and m not in ("slungload.cli", "slungload.__main__")}  # fmt: skip
    assert not {m: t for m, t in bad.items() if t}


def test_campaign_modules_import_only_those_listed_above_them():
    import slungload.studies.campaign as campaign

    lines = campaign.__doc__.split("one concept per module")[1].splitlines()
    rules = [k for k, line in enumerate(lines) if line.startswith("===")]
    order = [line.split()[0] for line in lines[rules[0] + 1 : rules[1]]]
    package = "slungload.studies.campaign"
    assert sorted(order) == sorted(m.rpartition(".")[2] for m in MODULES
                                   if m.startswith(package + "."))  # fmt: skip
    for k, name in enumerate(order):
        used = {t.rpartition(".")[2] for t in GRAPH[f"{package}.{name}"] if _in(t, package)}
        assert used <= set(order[:k]), (name, sorted(used - set(order[:k])))


OLD_API = {"CONTROLLERS", "METRICS", "CampaignResult", "CampaignSpec", "Controller",
           "GridAxis", "RandomAxis", "RunTask", "add_campaign_arguments", "campaign_command",
           "execute_run", "list_campaigns", "load_campaign", "read_runs",
           "register_controller", "controller", "controller_names", "run_campaign",
           "summarize"}  # fmt: skip


def test_campaign_package_exports_the_public_api():
    import slungload.studies.campaign as campaign

    assert set(campaign.__all__) == OLD_API
    namespace: dict = {}
    exec("from slungload.studies.campaign import *", namespace)
    assert OLD_API <= set(namespace)
    for name in OLD_API:
        value = getattr(campaign, name)
        home = getattr(value, "__module__", None)
        assert home is None or home.startswith("slungload.studies.campaign."), (name, home)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        campaign.nope  # noqa: B018


def test_the_cli_does_not_load_the_campaign_machinery():
    code = ("import sys, slungload.cli; print(sorted(m for m in ('pandas', 'distributed', "
            "'slungload.studies.campaign.spec', 'slungload.studies.campaign.run') "
            "if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert out.strip() == "[]"
