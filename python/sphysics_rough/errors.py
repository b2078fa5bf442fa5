"""The package's exceptions: one class per way a call can fail, so that callers catch what they
can handle. The core returns an error code (sph_kinds err_*) with its message; the binding
(sphysics_rough.core._binding) turns each code into one of these, the only place that does.

- ConfigError (a ValueError): bad input, a parameter out of its range, a combination the core
  does not build. Every message names the parameter, its value and what is allowed.
- SimulationError (a RuntimeError): a run stopped because its state failed the core's check,
  with ``step``, ``time``, ``particle`` (the original id, where one is to blame) and
  ``quantity``; its subclasses say which check:
  NonFiniteState (NaN or Inf), DensityOutOfWindow, ParticleLeftDomain, TimeStepCollapse.
- MissingExtra (an ImportError and a ValueError): a feature whose optional extra is not
  installed; the message is one line with the ``pip install`` that fixes it
  (sphysics_rough.extras).
"""
from __future__ import annotations


class ConfigError(ValueError):
    """Bad input: a parameter, a size or a combination that the core refuses."""


class MissingExtra(ImportError, ValueError):
    """A feature needs an optional extra that is not installed (one line: which pip install)."""


class SimulationError(RuntimeError):
    """A run stopped: its state failed the core's check after a step."""

    quantity = "state"

    def __init__(self, message: str, *, step: int | None = None, time: float | None = None,
                 particle: int | None = None) -> None:
        super().__init__(message)
        self.step, self.time, self.particle = step, time, particle


class NonFiniteState(SimulationError):
    """A position, velocity or density became NaN or Inf (a blow-up)."""

    quantity = "position, velocity or density"


class DensityOutOfWindow(SimulationError):
    """A density left [time.rho_min_ratio, time.rho_max_ratio] x rho0."""

    quantity = "density"


class ParticleLeftDomain(SimulationError):
    """A particle crossed a closed boundary of the domain."""

    quantity = "position"


class TimeStepCollapse(SimulationError):
    """The variable time step fell below its minimum (the flow is blowing up)."""

    quantity = "time step"


def shown_name(name) -> str:
    """A parameter name as an error message shows it: as given when it is plain text, else as
    Python writes it (quoted, control characters escaped: '', 'a\\nb', ' dx'), so that a message
    stays one line and an empty or odd name is visible."""
    text = str(name)
    if isinstance(name, str) and text and text.isprintable() and text.strip() == text:
        return text
    return repr(name)


def _exception_classes() -> dict:
    """core error code -> exception class, from the core manifest (which also generates the
    Fortran codes, sph_manifest err_*)."""
    from .model.core_manifest import ERRORS
    return {code: globals()[row.exception] for code, row in ERRORS.items()}


#: core error code (the core manifest's, err_* in Fortran) -> exception class
CODES = _exception_classes()


def from_core(code: int, message: str, *, default: type = ConfigError, step=None, time=None,
              particle: int | None = None) -> Exception:
    """The exception for a core error code and message; ``default`` where the code is unknown
    (a routine that reports failures of one kind only). ``particle``: the original id the core
    names (solver%error_particle; None or negative: none)."""
    cls = CODES.get(int(code), default) if code else default
    if issubclass(cls, SimulationError):
        return cls(message, step=step, time=time,
                   particle=int(particle) if particle is not None and particle >= 0 else None)
    return cls(message)
