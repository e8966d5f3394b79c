"""The flat character (``usdanim fit --shape flat``): the picture's cut-out on a sheet in
the picture plane, bound to the fitted skeleton (docs/DESIGN.md, "The fit as steps").

- :mod:`~usdanim.fit.flat.mesh` - the cut-out triangulated with interior points;
- :mod:`~usdanim.fit.flat.weights` - bone heat on the sheet;
- :mod:`~usdanim.fit.flat.pipeline` - :class:`FlatFit`, :func:`fit_flat`, the texture
  (the picture) and the quality figures.

Motions on it keep every bone in the plane: :mod:`usdanim.motion.flat`.
"""
