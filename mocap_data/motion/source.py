"""A source skeleton and its motion, as read from any mocap file, before retargeting.

Column-vector convention like the rest of the core: global_j = global_parent @ local_j and
pos_child = pos_parent + global_parent @ offset_child. Offsets and root positions are in the file's
own units until `scaled()` converts them to metres.
"""
from dataclasses import dataclass, field, replace

import numpy as np


@dataclass
class SourceMotion:
    path: str
    names: list            # J joint names (end sites included, named "<parent>_end")
    parents: np.ndarray    # (J,) parent index, -1 for roots; parents[j] < j
    offsets: np.ndarray    # (J,3) rest offset from the parent, in the parent's frame
    local_rots: np.ndarray  # (T,J,3,3)
    root_pos: np.ndarray   # (T,3) position of joint 0
    fps: float             # frame rate the header states (framerate.true_fps corrects it)
    units_to_m: float = None  # metres per file unit, when the format says so (ASF); else detected
    joint_pos_override: dict = field(default_factory=dict)  # j -> (T,3) local translation channels
    fmt: str = ""

    @property
    def num_frames(self):
        return self.local_rots.shape[0]

    def index(self, name):
        return self.names.index(name)

    def scaled(self, k):
        """Copy with lengths multiplied by k."""
        return replace(self, offsets=self.offsets * k, root_pos=self.root_pos * k,
                       joint_pos_override={j: v * k for j, v in self.joint_pos_override.items()})

    def fk(self, local_rots=None, root_pos=None):
        """Global rotations (T,J,3,3) and positions (T,J,3) of every joint."""
        local = self.local_rots if local_rots is None else local_rots
        root = self.root_pos if root_pos is None else root_pos
        T, J = local.shape[:2]
        glob = np.empty_like(local)
        pos = np.empty((T, J, 3))
        for j, p in enumerate(self.parents):
            if p < 0:
                glob[:, j] = local[:, j]
                pos[:, j] = root if j == 0 else self.offsets[j]
                continue
            glob[:, j] = glob[:, p] @ local[:, j]
            off = self.joint_pos_override.get(j)
            off = self.offsets[j] if off is None else off
            pos[:, j] = pos[:, p] + np.einsum("tij,tj->ti", glob[:, p], np.broadcast_to(off, (T, 3)))
        return glob, pos

    def rest_pose(self):
        """Zero-channel rest: identity rotations, root at the origin. Returns (global, pos) (1,J,..)."""
        J = len(self.names)
        local = np.broadcast_to(np.eye(3), (1, J, 3, 3)).copy()
        saved = self.joint_pos_override
        self.joint_pos_override = {}
        try:
            return self.fk(local, np.zeros((1, 3)))
        finally:
            self.joint_pos_override = saved

    def children(self, j):
        return [c for c, p in enumerate(self.parents) if p == j]
