"""Evaluation: the avoidance metrics, the held-out summary and the benchmarks of ``semavoid-eval``.

Importing the package registers the built-in benchmarks (``avoidance``, ``hpatches``, ``relpose``) and matchers
(``mnn``, ``lightglue``: :mod:`semavoid.eval.matchers`); plug-ins such as
``privacy`` register through the ``semavoid.benchmarks`` entry point (:func:`semavoid.eval.registry.load_plugins`).
"""

from . import bench_avoidance, bench_hpatches, bench_relpose, lightglue  # noqa: F401  (registration)
from .avoidance import evaluate_avoidance

__all__ = ["evaluate_avoidance"]
