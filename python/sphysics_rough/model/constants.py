"""Physical constants of the model, each written once (the layers above import them from here).

kappa is the core's: it comes from the core manifest (core_manifest.toml), from which the
Fortran module sph_manifest is generated.
"""
from __future__ import annotations

from .core_manifest import CONSTANTS

#: von Karman's constant (the core's, from the manifest)
KAPPA = CONSTANTS["kappa"]
#: the additive constant of the rough-bed log law U/u* = (1/kappa) ln(y/ks) + C_ROUGH
#: (Nikuradse 1933; Nezu & Nakagawa 1993, ch. 4)
C_ROUGH = 8.5

__all__ = ["KAPPA", "C_ROUGH"]
