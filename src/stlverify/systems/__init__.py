"""Continuous stochastic systems: certified STL satisfaction bounds and a controller.

- :mod:`stlverify.systems.system` — the JSON system file: ``x⁺ = f(x, u) + w``, Gaussian w.
- :mod:`stlverify.systems.partition` — rectilinear partitions, thresholds as edges.
- :mod:`stlverify.systems.gaussian` — Gaussian interval masses, rounded outward.
- :mod:`stlverify.systems.abstraction` — the interval MDP's per-axis bounds.
- :mod:`stlverify.systems.kernels` — the robust backup (numba, with a plain twin).
- :mod:`stlverify.systems.induction` — robust backward induction × the compiled monitor.
- :mod:`stlverify.systems.refine` — splitting the slabs that carry the gap.
- :mod:`stlverify.systems.controller` — the self-contained controller file.
- :mod:`stlverify.systems.simulate` — Monte Carlo of a controller on the true system.

The semantics is docs/semantics.md, "Continuous systems"; the guide is docs/continuous.md.
"""

from importlib import import_module

#: Public name -> the module that defines it (imported on first use: reading a file, or
#: refusing a bad one, need not load numba and scipy first).
_WHERE = {
    "Abstraction": "abstraction",
    "abstract": "abstraction",
    "estimate_bytes": "abstraction",
    "SystemCertificate": "induction",
    "certify_system": "induction",
    "Partition": "partition",
    "uniform_partition": "partition",
    "System": "system",
    "load_system": "system",
    "system_from_dict": "system",
}

__all__ = list(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f"stlverify.systems.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stlverify.systems' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
