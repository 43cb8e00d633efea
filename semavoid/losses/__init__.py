"""The distillation loss of the Misanthrope paper and optional extra terms: on the detection logit maps
(:mod:`~semavoid.losses.logits`) and on the dense descriptors (:mod:`~semavoid.losses.descriptors`).

Everything is computed in float32 with log-sum-exp, so AMP inputs (float16/bfloat16) and very large logits give
finite results.
"""

from .descriptors import DESCRIPTOR_LOSSES, cell_mask, descriptor_distillation
from .logits import (
    MaskedKL,
    logit_preservation,
    mask_probability_mass,
    masked_distillation_kl,
    masked_kl_per_image,
    mean_over_valid,
)

__all__ = [
    "MaskedKL",
    "DESCRIPTOR_LOSSES",
    "cell_mask",
    "descriptor_distillation",
    "masked_distillation_kl",
    "masked_kl_per_image",
    "logit_preservation",
    "mean_over_valid",
    "mask_probability_mass",
]
