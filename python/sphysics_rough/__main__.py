"""`python -m sphysics_rough` is the case runner (see sphysics_rough.case)."""
import sys

from .case import main

sys.exit(main())
