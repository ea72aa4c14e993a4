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


def lazy_module(name: str) -> ModuleType:
    """The module `name`, executed on the first read of one of its attributes.

    An already imported module is returned as it is. Imports of `name` elsewhere get the same
    module object (it is entered in ``sys.modules``), so code that reads it eagerly still works.

    Examples
    --------
    >>> sparse = lazy_module("scipy.sparse")
    >>> sparse.identity(2, format="csr").nnz
    2
    """
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)
    return module
