"""Certified answers without the model: sequential tests, interval MDPs, a certified gap.

- :mod:`stlverify.certify.sequential` — a policy's ``Pr[Φ]`` from roll-outs: Wald's SPRT, an
  always-valid confidence sequence, Hoeffding sample sizes; samplers and their adapters.
- :mod:`stlverify.certify.intervals` — an :class:`IntervalMDP` at joint confidence ``1 − δ``
  from sampled or logged transition counts.
- :mod:`stlverify.certify.robust` — robust backward induction on interval MDP × exact monitor:
  certified bounds on Pmax, a robust policy, a policy's certified lower bound and the
  certified optimality gap.
- :mod:`stlverify.certify.export` — the time-unrolled interval product as Storm's interval
  DRN, read back, and checked with stormpy.

The semantics is that of docs/semantics.md, "Beyond the fragment" (interval MDPs).
"""

from stlverify.certify.export import (
    IntervalUnrolledProduct,
    check_interval_drn,
    export_interval_drn,
    read_interval_drn,
    robust_reachability,
    unrolled_interval_product,
)
from stlverify.certify.intervals import (
    INTERVAL_METHODS,
    IntervalMDP,
    interval_mdp_from_counts,
    mdp_sampler,
    sample_counts,
    sample_interval_mdp,
)
from stlverify.certify.robust import (
    Certificate,
    RobustResult,
    ValidatedCertificate,
    certify,
    certify_known,
    robust_evaluate,
    robust_satisfaction,
)
from stlverify.certify.sequential import (
    ConfidenceSequence,
    SequenceResult,
    SequentialTest,
    SprtResult,
    batched,
    env_sampler,
    hoeffding_sample_size,
    policy_sampler,
    simulator_sampler,
    sprt,
)

__all__ = [
    "IntervalUnrolledProduct",
    "check_interval_drn",
    "export_interval_drn",
    "read_interval_drn",
    "robust_reachability",
    "unrolled_interval_product",
    "INTERVAL_METHODS",
    "IntervalMDP",
    "interval_mdp_from_counts",
    "mdp_sampler",
    "sample_counts",
    "sample_interval_mdp",
    "Certificate",
    "RobustResult",
    "ValidatedCertificate",
    "certify",
    "certify_known",
    "robust_evaluate",
    "robust_satisfaction",
    "ConfidenceSequence",
    "SequenceResult",
    "SequentialTest",
    "SprtResult",
    "batched",
    "env_sampler",
    "hoeffding_sample_size",
    "policy_sampler",
    "simulator_sampler",
    "sprt",
]
