"""What a fit needs of its template alone, computed once and kept by the caller.

A batch of pictures, or an editor refitting after every drag, fits one template
many times. :class:`PreparedTemplate` holds the template-only work of the body's
fit (:func:`usdanim.fit.body.steps.prepare_body`: roles, rings, head weights) and
of the binding (:func:`usdanim.fit.bind.pelvis_heat`, 1-3 s at 10k vertices, per
heat constant and influence count), each made on first use. It is an explicit
object the caller owns, not a module cache: two servers in one process do not share
it, and dropping it frees the arrays.
"""

from __future__ import annotations

import numpy as np

from usdanim.fit.bind import BindingOptions, pelvis_heat
from usdanim.fit.body.steps import BodyTemplate, prepare_body
from usdanim.template.model import Template

__all__ = ["PreparedTemplate"]


class PreparedTemplate:
    """The unposed ``template`` and its template-only results (made on first use).

    Not thread-safe: one per worker.
    """

    def __init__(self, template: Template) -> None:
        self.template = template
        self._body: BodyTemplate | None = None
        self._heat: dict[tuple[float, int], tuple[np.ndarray, np.ndarray]] = {}

    def body(self) -> BodyTemplate:
        """:func:`~usdanim.fit.body.steps.prepare_body` of the template."""
        if self._body is None:
            self._body = prepare_body(self.template)
        return self._body

    def heat(self, options: BindingOptions) -> tuple[np.ndarray, np.ndarray] | None:
        """:func:`~usdanim.fit.bind.pelvis_heat` of the template with ``options``' heat
        and influences, None when the binding does not use it (``weights="fitted"`` or
        no output binding)."""
        if options.weights != "template" or not options.output:
            return None
        key = (float(options.heat), int(options.influences))
        if key not in self._heat:
            self._heat[key] = pelvis_heat(self.template, *key)
        return self._heat[key]
