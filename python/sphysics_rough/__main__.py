"""`python -m sphysics_rough` is the console command `sphysics-rough` (sphysics_rough.command):
a subcommand per job; a case name alone runs that case."""
import sys

from .command import main

sys.exit(main())
