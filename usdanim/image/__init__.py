"""The 2D side of the pipeline (paper section 3): pictures, cut-out, contour loops, plates.

Modules: :mod:`~usdanim.image.io` (reading/writing pictures and masks),
:mod:`~usdanim.image.cutout` (GrabCut and the line-drawing path),
:mod:`~usdanim.image.contour` (contour loops), :mod:`~usdanim.image.inpaint`
(the background plate), :mod:`~usdanim.app.cutout` (all of it for one picture
file, as `usdanim cutout` runs it) and :mod:`~usdanim.image.sample` (the built-in sample
picture with its ground truth). Importing this package imports none of them.
"""

__all__: list[str] = []
