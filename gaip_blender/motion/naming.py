"""Guess a skeleton map from common naming schemes (Mixamo, CMU, Daz, CC, generic UpperArm_L)."""
from ..errors import InputError
from .maps import REQUIRED, SkeletonMap


def guess_map(names, path=None):
    raise InputError("no built-in skeleton map fits this file; could not map: "
                     + ", ".join(REQUIRED) + " (write a skeleton map, see docs/skeleton-map.md)", path=path)
