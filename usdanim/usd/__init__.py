"""USD at the edges: the only subpackage that imports ``pxr``."""
