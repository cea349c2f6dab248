"""Griffe extension for the API reference: Sphinx cross-reference roles as links.

The docstrings name other objects with Sphinx roles (``:func:`run_scenario```,
``:class:`~slungload.sim.scenario.Scenario```, ``:meth:`Scenario.updated```), which
mkdocstrings would show as plain text. After the package is loaded, every docstring's
roles become mkdocs-autorefs references: the name is resolved in the docstring's own scope
(its object, then the enclosing ones and their imports), ``~`` shows the last part only,
``title <target>`` shows the title. A name that resolves to nothing documented (e.g. a
CasADi function) is shown as code without a link (an optional reference: no warning).
Enabled in mkdocs.yml (mkdocstrings' python handler, ``extensions``).
"""

from __future__ import annotations

import html
import re

import griffe

ROLE = re.compile(r":(?:py:)?(func|class|meth|mod|attr|data|exc|obj|const|type):"
                  r"`(~?)([^`<]+?)(?:\s*<([^>`]+)>)?`")


def _resolve(obj: griffe.Object, target: str) -> str:
    """The full path of ``target`` as seen from ``obj``; ``target`` itself if unknown."""
    target = target.strip().lstrip(".")
    head, _, rest = target.partition(".")
    scope = obj
    while scope is not None:
        try:
            full = scope.resolve(head)
        except Exception:  # griffe's NameResolutionError, or an alias that cannot resolve
            scope = scope.parent
            continue
        return f"{full}.{rest}" if rest else full
    return target


def convert(text: str, obj: griffe.Object) -> str:
    """``text`` with each Sphinx role replaced by an optional autorefs reference."""

    def link(m: re.Match) -> str:
        tilde, name, target = m.group(2), m.group(3).strip(), m.group(4)
        if target is not None:  # :func:`title <target>`
            shown, target = name, target.strip()
        else:
            target = name
            shown = name.lstrip("~").rsplit(".", 1)[-1] if tilde else name
        full = _resolve(obj, target.lstrip("~"))
        return (f'<autoref identifier="{html.escape(full)}" optional>'
                f"<code>{html.escape(shown)}</code></autoref>")

    return ROLE.sub(link, text)


def _walk(obj: griffe.Object, seen: set[int]):
    if id(obj) in seen:
        return
    seen.add(id(obj))
    yield obj
    for member in obj.members.values():
        if member.is_alias:
            continue
        yield from _walk(member, seen)


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring's Sphinx roles once the whole package is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        for obj in _walk(pkg, set()):
            if obj.docstring is not None and ROLE.search(obj.docstring.value):
                obj.docstring.value = convert(obj.docstring.value, obj)
