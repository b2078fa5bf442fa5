"""The kinds of virtual instrument, declared once.

Each kind names its case parameter (``probes.<name>``: a list of positions), its code in the core
(fortran/sph_probes.f90, ``probe_<name>``), whether a position is a point or a horizontal
position, and the values one sample records, in the core's order, with units and long names.
The configuration's probe lists, the core's set-up, the layout and labels of ``probes.h5``, the
checkpoint's filter state, the readers and the report's table of probe means follow from these
declarations. Adding a kind: its declaration here, its sampling routine (and its case in
``probes_sample``, its counts in ``probe_coords`` / ``probe_values``) in sph_probes, its test.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .axes import VELOCITY_NAMES
from .core_manifest import PROBE_CODES


@dataclass(frozen=True)
class ProbeValue:
    name: str        # dataset name in the kind's group of probes.h5
    units: str       # UDUNITS
    long_name: str


@dataclass(frozen=True)
class ProbeKind:
    name: str                                          # probes.<name>, group <name>/ of probes.h5
    code: int                                          # the core's probe_<name> (core manifest)
    horizontal: bool                                   # a position is (x[, y]) (True) or a point
    values: Callable[[int], tuple[ProbeValue, ...]]    # per sample, in the core's order, by dim
    doc: str                                           # the case parameter's doc line
    method: str                                        # how the core samples it (probes.h5 "methods")
    filter_state: bool = False                         # a checkpoint keeps its low-pass memory

    def coords(self, dim: int) -> int:
        return dim - 1 if self.horizontal else dim

    def value_names(self, dim: int) -> list[str]:
        return [v.name for v in self.values(dim)]


_AXIS_LONG = {"u": "x", "v": "y", "w": "z (vertical)"}

PROBE_KINDS: dict[str, ProbeKind] = {k.name: k for k in (
    ProbeKind(
        "velocity", PROBE_CODES["velocity"], False,
        lambda dim: tuple(ProbeValue(c, "m s-1", f"volume-averaged velocity, {_AXIS_LONG[c]}")
                          for c in VELOCITY_NAMES[dim])
        + (ProbeValue("coverage", "1", "share of the sampling volume inside the fluid"),),
        "velocity probe centres [m], one [x, z] (3D: [x, y, z]) per probe",
        "Velocity: Shepard kernel interpolation of the fluid velocity averaged over the sampling volume "
        "(cylinder, vertical axis; 2D: x-z rectangle) by Gauss quadrature; nodes outside the fluid (colour "
        "function < 1/2) are left out (coverage)."),
    ProbeKind(
        "wave", PROBE_CODES["wave"], True,
        lambda dim: (ProbeValue("eta", "m", "free-surface elevation z"),
                     ProbeValue("eta_lowpass", "m", "free-surface elevation z, low-passed (lowpass_hz)")),
        "wave probe positions [m], one x (3D: [x, y]) per probe",
        "Elevation: column method, the highest z where the kernel colour function sum_j V_j W crosses 1/2, "
        "searched down from 2h above the highest free-surface particle (div r < surface_threshold) within h "
        "of the probe; optional causal 2nd-order Butterworth low-pass.",
        filter_state=True),
    ProbeKind(
        "pressure", PROBE_CODES["pressure"], False,
        lambda dim: (ProbeValue("p", "Pa", "pressure (Shepard interpolation of the fluid particles' pressure "
                                            "of the last force evaluation)"),
                     ProbeValue("colour", "1", "kernel colour function sum_j V_j W at the point (1 inside "
                                               "the fluid, 1/2 at the surface)")),
        "point pressure probe positions [m], one [x, z] (3D: [x, y, z]) per probe (a piezometer tapping, "
        "a pressure transducer)",
        "Pressure: Shepard kernel interpolation of the fluid pressure at the point; NaN where the colour "
        "function sum_j V_j W is below 1/2 (outside the fluid)."),
)}

#: how the sample times are chosen, for every kind
SCHEDULE_METHOD = "Sample times: the first step at or after each scheduled time (actual time recorded)."


def methods_text() -> str:
    return " ".join([k.method for k in PROBE_KINDS.values()] + [SCHEDULE_METHOD])


__all__ = ["ProbeKind", "ProbeValue", "PROBE_KINDS", "methods_text"]
