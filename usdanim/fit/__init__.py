"""Fitting the template to the picture (paper sections 3 and 4.1-4.4).

Numerical core on plain numpy arrays. What both shapes share is at the top
(:mod:`~usdanim.fit.character`, :mod:`~usdanim.fit.bind`, :mod:`~usdanim.fit.quality`,
:mod:`~usdanim.fit.overlay`, :mod:`~usdanim.fit.polyline`, :mod:`~usdanim.fit.raster`);
:mod:`usdanim.fit.joints` places and poses the template on the picture's joints and
:mod:`usdanim.fit.body` fits the inflated body, one module per step:

- :mod:`~usdanim.fit.joints.place` - step 1, similarity between template and picture;
- :mod:`~usdanim.fit.joints.pose2d` - step 2, 2D IK in the view plane to given joints (LBS);
- :mod:`~usdanim.fit.joints.joints2d` - 2D joints of a file mapped to the template's joints;
- :mod:`~usdanim.fit.body.silhouette` - step 3, the outer silhouette loop (Hertzmann);
- :mod:`~usdanim.fit.body.correspond` - step 4 (4.1), anchors S' and the spreading rule;
- :mod:`~usdanim.fit.body.skin` - step 5 (4.2), the T ⇒ I step of Igarashi et al.;
- :mod:`~usdanim.fit.body.skeleton_fit` - step 6 (4.3), joints by barycentric coordinates;
- :mod:`~usdanim.fit.body.thickness` - step 7 (4.4), depth scaled by D'/D;
- :mod:`~usdanim.fit.polyline` - closed 2D polylines (arc length, foot points);
- :mod:`~usdanim.fit.body.pipeline` - the steps in order, re-runs from any step (``fit_template``).

Frames: world metres, y up, the picture camera orthographic looking down -z;
2D quantities are the projection ``(x, y)``.
"""

from usdanim.fit.body.correspond import auto_anchors, loop_parameters, spread, user_anchors
from usdanim.fit.body.silhouette import outer_silhouette_loop, silhouette_edges
from usdanim.fit.body.skeleton_fit import JointBinding, apply_binding, bind_joints
from usdanim.fit.body.skin import SkinFit, fit_skin, prepare_skin_fit
from usdanim.fit.body.thickness import Thickness, adjust_depth, bone_distances, thickness_ratios
from usdanim.fit.joints.place import Similarity2D, similarity_from_bounds, similarity_from_points
from usdanim.fit.joints.pose2d import aim_in_view_plane, pose_template

__all__ = [
    "Similarity2D",
    "similarity_from_bounds",
    "similarity_from_points",
    "aim_in_view_plane",
    "pose_template",
    "outer_silhouette_loop",
    "silhouette_edges",
    "auto_anchors",
    "loop_parameters",
    "spread",
    "user_anchors",
    "SkinFit",
    "prepare_skin_fit",
    "fit_skin",
    "JointBinding",
    "bind_joints",
    "apply_binding",
    "Thickness",
    "bone_distances",
    "thickness_ratios",
    "adjust_depth",
]
