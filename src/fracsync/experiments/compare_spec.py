"""The compare specs' former module: they are :mod:`fracsync.experiments.compare.spec` now.

Kept so that imports written against this name (``fracsync.experiments.claims``) still work;
new code imports from :mod:`fracsync.experiments.compare`.
"""

from .compare.spec import CompareSpec, load_compare_spec

__all__ = ["CompareSpec", "load_compare_spec"]
