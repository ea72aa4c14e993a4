"""MDP × monitor: the F-MDP, MDP × exact monitor and the τ-MDP, and the backup kernel.

:mod:`stlverify.product.core` holds the products and their protocol
(:class:`~stlverify.product.core.ProductModel`); :mod:`stlverify.product.kernels` the compiled
Bellman backup that :meth:`Product.backup <stlverify.product.core.Product.backup>` runs, kept
beside the product whose tables it reads.
"""

from stlverify.product.core import (
    COMPILED_FROM,
    FlagMDP,
    Labelling,
    Product,
    ProductModel,
    TauMDP,
    as_decomposition,
    check_initial_state,
    check_variables,
    exact_product,
    label_states,
)

__all__ = [
    "Labelling",
    "label_states",
    "ProductModel",
    "Product",
    "FlagMDP",
    "TauMDP",
    "exact_product",
    "as_decomposition",
    "check_initial_state",
    "check_variables",
    "COMPILED_FROM",
]
