"""Upstream SPHysics 2D: reading its case files and outputs (upstream) and comparing particle
states and global quantities with them (compare)."""
from .upstream import *  # noqa: F401,F403  (the upstream case reader is this package's API)
from .upstream import __all__  # noqa: F401
