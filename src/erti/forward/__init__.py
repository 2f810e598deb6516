"""The closed-form forward model: one wedge's transient from facets and a ceiling.

Python-facing: :func:`wedge_transient`, :func:`facet_transient`,
:func:`ceiling_transient`, :func:`facet_light`, :func:`hidden_facets`,
:func:`kernel_inputs`; :func:`gaussian_irf` is :func:`erti.irf.gaussian_irf`, re-exported
for existing callers.
Numba kernels (for the sampler): :func:`transient_into`, :func:`model_into`,
:func:`convolve_irf_into`, :func:`gaussian_loglik`, :func:`model_loglik` (model +
log-likelihood in one call), :func:`hidden_facets_into`, :func:`any_facet_hidden`,
:func:`occluded_ceiling_into`, :func:`work_size`.
The equations are in docs/model.md.
"""

from erti.forward.kernels import (
    WORK_PER_FACET,
    any_facet_hidden,
    convolve_irf_into,
    gaussian_loglik,
    hidden_facets_into,
    model_into,
    model_loglik,
    occluded_ceiling_into,
    transient_into,
    work_size,
)
from erti.forward.model import (
    FacetLight,
    KernelInputs,
    ceiling_transient,
    facet_light,
    facet_transient,
    hidden_facets,
    kernel_inputs,
    wedge_transient,
)
from erti.irf import gaussian_irf  # re-export (erti.inference.init uses it)

__all__ = [
    "WORK_PER_FACET",
    "FacetLight",
    "KernelInputs",
    "any_facet_hidden",
    "ceiling_transient",
    "convolve_irf_into",
    "facet_light",
    "facet_transient",
    "gaussian_irf",
    "gaussian_loglik",
    "hidden_facets",
    "hidden_facets_into",
    "kernel_inputs",
    "model_into",
    "model_loglik",
    "occluded_ceiling_into",
    "transient_into",
    "wedge_transient",
    "work_size",
]
