"""Run the Examples section of every docstring in the installed package."""

import doctest
import importlib
import pkgutil

import pytest

import stlverify

# Modules whose examples need an optional extra are skipped when it is missing.
OPTIONAL = {
    "stlverify.strategies": "hypothesis",
    "stlverify.storm": "stormpy",
    "stlverify.mdp.prism": "stormpy",
    "stlverify.envs": "gymnasium",
}


def _available(name):
    try:
        importlib.import_module(OPTIONAL[name])
    except ImportError:
        return False
    return True

INFOS = list(pkgutil.walk_packages(stlverify.__path__, prefix="stlverify."))
MODULES = sorted(info.name for info in INFOS)
# Packages only re-export what their modules define; the examples live in those modules.
LEAF_MODULES = sorted(info.name for info in INFOS if not info.ispkg)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    if name in OPTIONAL:
        pytest.importorskip(OPTIONAL[name])
    module = importlib.import_module(name)
    result = doctest.testmod(
        module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS, verbose=False
    )
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_every_public_module_has_examples():
    # A module that documents public functions should show how to call them.
    without = []
    for name in LEAF_MODULES:
        if name in OPTIONAL and not _available(name):
            continue
        module = importlib.import_module(name)
        # the command line's modules are documented by --help and docs/cli.md
        if name.rsplit(".", 1)[-1].startswith("_") or name.startswith("stlverify.cli."):
            continue
        finder = doctest.DocTestFinder()
        if not any(test.examples for test in finder.find(module)):
            without.append(name)
    assert not without, f"modules without a runnable example: {without}"


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "document", ["README.md", "docs/stl.md", "docs/models.md", "docs/solve.md", "docs/learning.md",
                 "docs/problem.md"]
)
def test_documentation_examples(document):
    result = doctest.testfile(
        str(ROOT / document), module_relative=False,
        optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS,
    )
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed"
