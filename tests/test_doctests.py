"""Run the Examples section of every docstring in the installed package."""

import doctest
import importlib
import pkgutil

import pytest
from conftest import REQUIRE_EXTRAS, extra

import stlverify

# Modules whose examples need an optional extra are skipped when it is missing.
OPTIONAL = {
    "stlverify.strategies": "hypothesis",
    "stlverify.storm": "stormpy",
    "stlverify.mdp.prism": "stormpy",
    "stlverify.mdp.umb": "stormpy",
    "stlverify.mdp.builder": "stormpy",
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
        extra(OPTIONAL[name])
    module = importlib.import_module(name)
    # examples that use an extra the module itself does not import (say, a sampler over a
    # Gymnasium environment): skipped without it, like a document's
    source = "".join(example.source for test in doctest.DocTestFinder().find(module)
                     for example in test.examples)
    for needed in _extras_in(source):
        extra(needed)
    result = doctest.testmod(
        module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS, verbose=False
    )
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_every_public_module_has_examples():
    # A module that documents public functions should show how to call them.
    without = []
    for name in LEAF_MODULES:
        if name in OPTIONAL and not _available(name) and not REQUIRE_EXTRAS:
            continue  # in CI the import below fails instead
        module = importlib.import_module(name)
        # the command line's modules are documented by --help and docs/cli.md
        if name.rsplit(".", 1)[-1].startswith("_") or name.startswith("stlverify.cli."):
            continue
        finder = doctest.DocTestFinder()
        if not any(test.examples for test in finder.find(module)):
            without.append(name)
    assert not without, f"modules without a runnable example: {without}"


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]

#: What in a document's examples needs an extra: the text, and the module it imports.
DOCUMENT_EXTRAS = {
    "load_prism": "stormpy", "load_jani": "stormpy", "stlverify.storm": "stormpy",
    "stlverify.mdp.prism": "stormpy", "gymnasium": "gymnasium", "stlverify.envs": "gymnasium",
}


def _extras_in(source):
    """The optional modules that examples with this source need."""
    return sorted({module for text, module in DOCUMENT_EXTRAS.items() if text in source})


def _document_extras(path):
    """The optional modules a document's examples import, read off their source."""
    parser = doctest.DocTestParser()
    return _extras_in("".join(example.source for example in
                              parser.get_examples(path.read_text(encoding="utf-8"))))


@pytest.mark.parametrize(
    "document", ["README.md", "docs/stl.md", "docs/models.md", "docs/solve.md", "docs/learning.md",
                 "docs/problem.md"]
)
def test_documentation_examples(document):
    for module in _document_extras(ROOT / document):
        extra(module)  # skipped without it, except in CI
    result = doctest.testfile(
        str(ROOT / document), module_relative=False,
        optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS,
    )
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed"
