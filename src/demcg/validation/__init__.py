"""Check demcg against the reference programs, field by field: MercuryCG, LAMMPS and LIGGGHTS.

The toolkit users call to compare their own runs (the project's own agreement tests are in
``tests/validation/``):

* :mod:`demcg.validation.mercurycg`: read MercuryCG ``.stat`` files, set up the equivalent grid and kernel,
  compute the sums with MercuryCG's conventions (fixed particles as a boundary, its Gauss line integral, its
  visiting rule, no periodic images) and map them onto its columns and sign;
* :mod:`demcg.validation.lammps`: read LAMMPS ``fix ave/chunk`` / ``fix ave/time`` profiles and map demcg's
  sums onto their columns (``compute stress/atom``, ``stress/cartesian``, per-atom averages);
* :mod:`demcg.validation.deviation`: how far two arrays are apart (:func:`deviation`), means of sums.

Usage::

    from demcg import validation
    stat = validation.read_stat("chute.Z.Gauss_w0.5.stat")
    dev = validation.compare_mercurycg(stat, list(demcg.read_series("chute.data", "all")))
"""

from __future__ import annotations

from .deviation import Deviation, deviation, mean_sums
from .lammps import (
    LAMMPS_SYM,
    LammpsProfile,
    bin_per_atom,
    lammps_atom_average_columns,
    lammps_chunk_columns,
    lammps_slab_grid,
    normal_only,
    read_ave_chunk,
    read_ave_time,
    stress_cartesian_columns,
    unit_masses,
)
from .mercurycg import (
    MERCURY_FIELDS,
    MERCURY_SUMS,
    MercuryStat,
    compare_mercurycg,
    mercurycg_blocks,
    mercurycg_columns,
    mercurycg_grid,
    mercurycg_kernel,
    mercurycg_mean_sums,
    mercurycg_setup,
    mercurycg_sums,
    read_stat,
)

__all__ = [
    "MercuryStat", "read_stat", "mercurycg_kernel", "mercurycg_grid", "mercurycg_setup", "mercurycg_sums",
    "mercurycg_columns", "mean_sums", "MERCURY_FIELDS", "Deviation", "deviation",
    "LammpsProfile", "read_ave_chunk", "read_ave_time", "lammps_slab_grid", "lammps_chunk_columns",
    "lammps_atom_average_columns", "stress_cartesian_columns", "normal_only", "unit_masses",
    "bin_per_atom", "LAMMPS_SYM", "mercurycg_blocks", "compare_mercurycg",
    "MERCURY_SUMS", "mercurycg_mean_sums",
]
