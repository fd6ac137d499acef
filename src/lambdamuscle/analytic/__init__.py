"""Independent analytic oracle for the FE material laws (pure NumPy/SciPy, hand-derived).

Closed-form Cauchy / first Piola stresses and strain energies of the uncoupled hyperelastic laws
(neo-Hookean, Mooney-Rivlin, trans-iso Mooney-Rivlin as FEBio, Blemker 2005 as FEBio's
"muscle material") for any deformation gradient, plus homogeneous test deformations with the
fibres along x.  No DOLFINx, no UFL, no automatic differentiation.
"""

from .constitutive import (
    cauchy_stress,
    first_piola,
    invariant_derivatives,
    kinematics,
    strain_energy,
    volumetric_energy,
    volumetric_pressure,
)
from .fibres import (
    acosh_ratio,
    acosh_squared,
    blemker_active,
    blemker_fibre_energy,
    blemker_fibre_stress,
    blemker_passive,
    effective_c3,
    transiso_c6,
    transiso_fibre_energy,
    transiso_fibre_stress,
)
from .homogeneous import (
    BiaxialResult,
    ShearResult,
    UniaxialResult,
    equibiaxial,
    simple_shear,
    uniaxial,
    uniaxial_incompressible,
)
from .params import LAWS, Blemker, MooneyRivlin, NeoHookean, TransIsoMooneyRivlin, as_params

__all__ = [
    "LAWS",
    "BiaxialResult",
    "Blemker",
    "MooneyRivlin",
    "NeoHookean",
    "ShearResult",
    "TransIsoMooneyRivlin",
    "UniaxialResult",
    "acosh_ratio",
    "acosh_squared",
    "as_params",
    "blemker_active",
    "blemker_fibre_energy",
    "blemker_fibre_stress",
    "blemker_passive",
    "cauchy_stress",
    "effective_c3",
    "equibiaxial",
    "first_piola",
    "invariant_derivatives",
    "kinematics",
    "simple_shear",
    "strain_energy",
    "transiso_c6",
    "transiso_fibre_energy",
    "transiso_fibre_stress",
    "uniaxial",
    "uniaxial_incompressible",
    "volumetric_energy",
    "volumetric_pressure",
]
