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

from stlverify.systems.abstraction import Abstraction, abstract, estimate_bytes
from stlverify.systems.induction import SystemCertificate, certify_system
from stlverify.systems.partition import Partition, uniform_partition
from stlverify.systems.system import System, load_system, system_from_dict

__all__ = [
    "Abstraction",
    "abstract",
    "estimate_bytes",
    "SystemCertificate",
    "certify_system",
    "Partition",
    "uniform_partition",
    "System",
    "load_system",
    "system_from_dict",
]
