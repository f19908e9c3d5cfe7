"""Synthesised T-pose reference for rigs whose rest is not a T-pose (cmu-cc). Work in progress."""
from ..errors import InputError


def synthesize_reference(src, idx, marks, glob, pos, A):
    raise InputError("this rig's rest pose is not a T-pose and synthesising one is not implemented yet; "
                     "give a skeleton map with \"rest\": {\"tpose_frame\": N}", path=src.path)
