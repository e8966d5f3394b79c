"""USD at the edges: with ``usdanim.blender`` the only code that imports ``pxr``."""
