"""Analysis of coarse-grained profiles: reading profile CSVs and fitting the validation laws.

See :mod:`demcg.analysis.profiles` and :mod:`demcg.analysis.fits`.
"""

from __future__ import annotations

from .fits import (
    BagnoldFit,
    HydrostaticFit,
    JanssenFit,
    MuIFit,
    PhiIFit,
    fit_bagnold,
    fit_hydrostatic,
    fit_janssen,
    fit_mui,
    fit_phi_i,
)
from .profiles import Profile, bed_limits, read_profile, surface_height

__all__ = [
    "BagnoldFit",
    "HydrostaticFit",
    "JanssenFit",
    "MuIFit",
    "PhiIFit",
    "Profile",
    "bed_limits",
    "fit_bagnold",
    "fit_hydrostatic",
    "fit_janssen",
    "fit_mui",
    "fit_phi_i",
    "read_profile",
    "surface_height",
]
