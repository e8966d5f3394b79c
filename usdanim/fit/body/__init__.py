"""The inflated body: the paper's sections 4.1-4.5 for a 3D template fitted to a contour.

- :mod:`~usdanim.fit.body.silhouette` - the outer silhouette loop (Hertzmann);
- :mod:`~usdanim.fit.body.correspond` - 4.1, anchors S' and the spreading rule;
- :mod:`~usdanim.fit.body.girth` - the template shaped like the picture for the correspondences;
- :mod:`~usdanim.fit.body.skin` - 4.2, the T => I step of Igarashi et al.;
- :mod:`~usdanim.fit.body.holes` - gaps the outer loop cannot reach;
- :mod:`~usdanim.fit.body.skeleton_fit` - 4.3, joints by barycentric coordinates;
- :mod:`~usdanim.fit.body.thickness` - 4.4, depth scaled by D'/D;
- :mod:`~usdanim.fit.body.texture` - 4.5, texture completion;
- :mod:`~usdanim.fit.body.pipeline` - the steps in order on a Template and a contour.

Frames: world metres, y up, the picture camera orthographic looking down -z;
2D quantities are the projection ``(x, y)``.
"""
