"""The compiled coarse-graining loops (numba): deposit particles and contact segments; no I/O.

* :mod:`.sums`: :class:`Sums`, the output contract of every mesh's ``deposit``;
* :mod:`.items`: snapshot -> weighted points and segments (numpy), the accumulator channel layout;
* :mod:`.kfuncs`: scalar kernel mathematics (numba), shared with :mod:`demcg.kernels`;
* :mod:`.uniform`: the deposit loops on uniform grids (numba, parallel, race-free slab colouring).
"""

from .items import CHANNELS, N_CHANNELS, Items, prepare_items, sums_from_acc
from .sums import SUM_NAMES, Sums

__all__ = ["Sums", "SUM_NAMES", "CHANNELS", "N_CHANNELS", "Items", "prepare_items", "sums_from_acc"]
