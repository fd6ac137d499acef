"""Hyperelastic tissue laws, uncoupled into a deviatoric part and a volumetric part U(J).

Every law is a dataclass of its parameters (FEBio's names where FEBio has the law) with
UFL methods for its deviatoric strain energy and, for fibre-reinforced laws, its fibre stress
``s(lam_bar) = dW/dlam_bar`` (a first Piola traction per reference area along the fibre). The
FE formulation adds ``U(J)`` through its mixed (u, p, J) or displacement-only treatment.
"""

from lambdamuscle.materials.base import MaterialError, UncoupledMaterial
from lambdamuscle.materials.blemker import Blemker
from lambdamuscle.materials.isotropic import MooneyRivlin, NeoHookean
from lambdamuscle.materials.registry import MATERIALS, make_material
from lambdamuscle.materials.trans_iso import TransIsoMooneyRivlin

__all__ = [
    "MATERIALS",
    "Blemker",
    "MaterialError",
    "MooneyRivlin",
    "NeoHookean",
    "TransIsoMooneyRivlin",
    "UncoupledMaterial",
    "make_material",
]
