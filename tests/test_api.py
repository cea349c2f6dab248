"""The package's public API: every exported name resolves, and the import stays light."""

import subprocess
import sys

import slungload


def test_every_exported_name_resolves():
    for name in slungload.__all__:
        assert getattr(slungload, name) is not None, name
    assert sorted(dir(slungload)) == sorted(slungload.__all__)


def test_import_does_not_load_casadi_or_the_models():
    code = "import sys, slungload; print('casadi' in sys.modules, 'numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]
