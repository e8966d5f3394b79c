"""usdanim: bring characters in pictures to life, in USD.

Conventions used throughout (see docs/DESIGN.md):

- World: metres, y up, right-handed, characters face +z.
- 4×4 matrices follow USD: row vectors, ``p_world = p_local @ M``, translation
  in ``M[3, :3]``; a joint's world matrix is ``local @ parent_world``.
- Quaternions in numpy are scalar-last ``(x, y, z, w)`` as in scipy; USD's
  real-first ``Gf.Quat`` appears only in :mod:`usdanim.usd`.
- Picture pixels: x right, y down, origin at the top-left corner, pixel
  centres at +0.5.
"""

__version__ = "0.1.0"
