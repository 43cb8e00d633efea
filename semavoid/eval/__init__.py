"""Evaluation: the avoidance metrics, the held-out summary and the benchmarks of ``semavoid-eval``.

Importing the package loads no benchmark (training imports it for its summary): the built-in benchmarks
(``avoidance``, ``hpatches``, ``relpose``) and matchers (``mnn``, ``lightglue``: :mod:`semavoid.eval.matching.matchers`)
register the first time their registry is read; plug-ins such as ``privacy`` register through the
``semavoid.benchmarks`` entry point (:func:`semavoid.eval.core.registry.load_plugins`).
"""

from .avoidance.rates import evaluate_avoidance

__all__ = ["evaluate_avoidance"]
