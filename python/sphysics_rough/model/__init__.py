"""The model layer: the case configuration (its schema, validation and loading), the core option
table and its resolution, the scene generators, the rough bed, the numerics profiles and the
probe-kind declarations. Imports nothing from the layers above (core, instruments, studies)."""
