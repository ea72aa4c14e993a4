"""Modules imported on first use, so that a command loads only what its work needs.

``stlverify solve`` on a grid world needs NumPy, not SciPy: a grid world computes the rows it
is asked for from its geometry (:meth:`stlverify.mdp.GridWorld.rows`), and the solver over the
reachable states reads nothing else. Importing ``scipy.sparse`` costs a fresh process about
0.1–0.3 s — as much as a small problem's whole solve — so the modules on that path import it
through :func:`lazy_module`, which loads it on the first attribute read.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

__all__ = ["lazy_module"]


class _Deferred(ModuleType):
    """Stands for a module not imported yet; the first attribute read imports it."""

    def __getattr__(self, attribute: str):
        module = importlib.import_module(self.__name__)
        # later reads find the module's names here, without this method
        self.__dict__.update(module.__dict__)
        return getattr(module, attribute)


def lazy_module(name: str) -> ModuleType:
    """The module `name`, imported on the first read of one of its attributes.

    An already imported module is returned as it is; otherwise a stand-in that imports it
    (and its parent packages) on first use. Imports of `name` elsewhere are unaffected: they
    import the real module, which the stand-in then reads.

    Examples
    --------
    >>> sparse = lazy_module("scipy.sparse")
    >>> sparse.identity(2, format="csr").nnz
    2
    """
    if name in sys.modules:
        return sys.modules[name]
    if importlib.util.find_spec(name.partition(".")[0]) is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    return _Deferred(name)
