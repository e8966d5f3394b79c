"""Where the character's joints are in the picture, and the template placed and posed on them.

- :mod:`~usdanim.fit.joints.place` - similarities between template and picture (step ``place``);
- :mod:`~usdanim.fit.joints.pose2d` - 2D IK in the view plane to given joints (LBS);
- :mod:`~usdanim.fit.joints.joints2d` - 2D joints of a file mapped to the template's joints;
- :mod:`~usdanim.fit.joints.shape_joints` - 2D joints from the cut-out's shape (no learned model).

Pixels: x right, y down, pixel centres at +0.5; world metres, y up.
"""
