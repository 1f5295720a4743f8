"""The compiled coarse-graining loops (numba): deposit particles and contact segments; no I/O."""

from .sums import SUM_NAMES, Sums

__all__ = ["Sums", "SUM_NAMES"]
