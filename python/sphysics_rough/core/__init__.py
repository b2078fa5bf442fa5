"""The run layer: the binding to the Fortran core (the only caller of the f90wrap module), the
Simulation (the public API of a run), checkpoints, HDF5 and ParaView files, the probe recorder
and the resource estimate. Imports the model layer, never the instruments or the studies."""
