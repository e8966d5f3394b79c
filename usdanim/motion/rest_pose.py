"""The skeleton motions are retargeted onto: a template's, with its own rest pose.

A fitted character's bind and rest pose is its picture pose; the template's own
rest pose (T or A), which retargeting starts from, is kept in its fitting record
(``usdanim:fit:templateRestTransforms``) as (J, 4, 4) local transforms, row-major,
metres, y up.
"""

from __future__ import annotations

import logging

import numpy as np

from usdanim.skeleton import Skeleton
from usdanim.template.model import Template

__all__ = ["rest_skeleton"]

log = logging.getLogger(__name__)


def rest_skeleton(template: Template, template_rest: np.ndarray | None = None) -> Skeleton:
    """The skeleton (and rest pose) motions are retargeted onto.

    ``template_rest`` (J, 4, 4) local transforms from a fitting record replace
    the rest pose when their bone offsets are the skeleton's (a fitted
    character whose bones kept the template's lengths); otherwise the stage's
    own rest pose is used and a warning says so.
    """
    skel = template.skeleton
    if template_rest is None:
        return skel
    rest = np.asarray(template_rest, dtype=np.float64)
    if rest.shape == skel.rest_local.shape:
        lengths = np.linalg.norm(rest[:, 3, :3], axis=1)
        own = np.linalg.norm(skel.rest_local[:, 3, :3], axis=1)
        if np.allclose(lengths[skel.parents >= 0], own[skel.parents >= 0], rtol=1e-4, atol=1e-6):
            return Skeleton(skel.names, skel.parents, rest, skel.blends)
    log.warning(
        "the fitting record's template rest pose does not fit this skeleton's bones; "
        "retargeting from the stage's rest pose"
    )
    return skel
