"""The documentation site builds with ``mkdocs build --strict``, without a single warning.

Needs the ``docs`` extra (mkdocs, mkdocstrings[python]); skipped without it.
"""

import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import extra

import stlverify

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"
# Modules without a page in the API reference: the command line (the package, its
# subcommand modules and the script's entry, documented by --help and docs/cli.md) and the
# compiled kernels behind the solvers and the learner.
UNDOCUMENTED = {"stlverify.cli", "stlverify.command", "stlverify.product.kernels",
                "stlverify.learn.kernels"}


def _documented_modules():
    names = set()
    for page in API.glob("*.md"):
        names.update(re.findall(r"^::: (stlverify[\w.]*)\s*$", page.read_text(), re.MULTILINE))
    return names


def test_every_public_module_has_an_api_page():
    modules = {info.name for info in pkgutil.walk_packages(stlverify.__path__, "stlverify.")
               if not info.name.rsplit(".", 1)[-1].startswith("_")}
    modules = {name for name in modules if not name.startswith("stlverify.cli.")}  # the CLI's
    missing = sorted(modules - UNDOCUMENTED - _documented_modules())
    assert not missing, f"add a '::: <module>' line to a page of docs/api/ for: {missing}"


def test_site_builds_without_warnings(tmp_path):
    extra("mkdocs")
    extra("mkdocstrings")
    extra("mkdocstrings_handlers.python")
    site = tmp_path / "site"
    result = subprocess.run(  # the timeout is a hang guard for CI, not a speed requirement
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT, capture_output=True, text=True, timeout=900, check=False,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    warnings = [line for line in output.splitlines()
                if re.match(r"\s*(WARNING|ERROR)\b", line)]
    assert not warnings, "\n".join(warnings)
    # The API reference is generated from the docstrings, numpy style.
    page = (site / "api" / "solve" / "index.html").read_text(encoding="utf-8")
    assert 'id="stlverify.solve.backward.max_satisfaction"' in page
    assert "Parameters" in page and "Returns" in page
