"""The API reference's griffe extension: Sphinx roles become cross-references, resolved in
the docstring's own scope."""

import importlib.util
from pathlib import Path

import pytest

griffe = pytest.importorskip("griffe")  # the docs extra

ROOT = Path(__file__).resolve().parents[1]


def _extension():
    spec = importlib.util.spec_from_file_location("sphinx_roles",
                                                  ROOT / "docs_ext" / "sphinx_roles.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_roles_resolve_in_scope_and_keep_what_they_show(tmp_path):
    pkg = tmp_path / "toypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""See :mod:`toypkg.sub`."""\n')
    (pkg / "sub.py").write_text(
        '"""Sub."""\n'
        "from toypkg.other import Thing\n\n"
        "def helper():\n"
        '    """Uses :class:`Thing`, :meth:`Thing.go`, :func:`~toypkg.sub.helper`, '
        ':func:`the helper <helper>` and :func:`casadi.external`."""\n')
    (pkg / "other.py").write_text('class Thing:\n    def go(self):\n        pass\n')
    ext = _extension()
    loaded = griffe.load("toypkg", search_paths=[str(tmp_path)],
                         extensions=griffe.load_extensions(ext.SphinxRoles()))
    doc = loaded["sub.helper"].docstring.value
    assert ":class:" not in doc and ":func:" not in doc and ":meth:" not in doc
    assert '<autoref identifier="toypkg.other.Thing" optional><code>Thing</code>' in doc
    assert ('<autoref identifier="toypkg.other.Thing.go" optional><code>Thing.go</code>'
            in doc)
    assert '<autoref identifier="toypkg.sub.helper" optional><code>helper</code>' in doc
    assert '<code>the helper</code>' in doc
    # an outside name keeps its text (an optional reference: no link, no warning)
    assert '<autoref identifier="casadi.external" optional><code>casadi.external</code>' in doc
    assert 'identifier="toypkg.sub"' in loaded.docstring.value
