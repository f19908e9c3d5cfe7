"""Skeleton graphs for the s-GC layers (paper §3.3, Fig. 3) -- numpy only.

Three graphs: the simplified six-node IMU tree (3c, root = pelvis sensor, node order = TransPose IMU
order), the 16-joint trunk (3b, order = skeleton.TRUNK_JOINTS) and the 24-joint SMPL tree (3a).

Each graph yields kernels (K, v, v): K = 3 subsets (self, centripetal, centrifugal; eq. 2) or K = 1
("Uni": one adjacency A + I). Normalisation D^-1/2 . D^-1/2 uses the degree of the whole
neighbourhood A + I (eq. 1): a per-subset degree would be zero for the root's centripetal row and
every leaf's centrifugal row.
"""
import numpy as np

from gaip_mocap.gaip_blender import skeleton as S


class Graph:
    def __init__(self, name, parents):
        self.name = name
        self.parents = np.asarray(parents, dtype=np.int64)
        self.num_nodes = len(self.parents)
        roots = np.flatnonzero(self.parents < 0)
        if len(roots) != 1:
            raise ValueError(f"graph {name!r} must have exactly one root, has {len(roots)}")
        self.root = int(roots[0])

    def adjacency(self):
        """Symmetric 0/1 adjacency A without self loops."""
        a = np.zeros((self.num_nodes, self.num_nodes))
        for j, p in enumerate(self.parents):
            if p >= 0:
                a[j, p] = a[p, j] = 1.0
        return a

    def distances(self):
        """Topological distance r_i of each node to the root (BFS over the tree)."""
        a = self.adjacency()
        dist = np.full(self.num_nodes, -1, dtype=np.int64)
        dist[self.root] = 0
        frontier = [self.root]
        while frontier:
            nxt = []
            for i in frontier:
                for j in np.flatnonzero(a[i]):
                    if dist[j] < 0:
                        dist[j] = dist[i] + 1
                        nxt.append(j)
            frontier = nxt
        if (dist < 0).any():
            raise ValueError(f"graph {self.name!r} is not connected")
        return dist

    def subsets(self):
        """Eq. 2: (3, v, v) 0/1 masks over the neighbourhood A + I: r_j = r_i, r_j < r_i, r_j > r_i."""
        nb = self.adjacency() + np.eye(self.num_nodes)
        r = self.distances()
        ri, rj = r[:, None], r[None, :]
        return np.stack([nb * (rj == ri), nb * (rj < ri), nb * (rj > ri)])

    def kernels(self, uni=False):
        """Normalised initial kernels (K, v, v) and their 0/1 masks (K, v, v)."""
        masks = (self.adjacency() + np.eye(self.num_nodes))[None] if uni else self.subsets()
        deg = (self.adjacency() + np.eye(self.num_nodes)).sum(axis=1)
        d = 1.0 / np.sqrt(deg)
        return masks, d


def _sub_parents(joints, parents=S.PARENTS):
    """Parents of a joint subset re-indexed into the subset (each parent must be in the subset)."""
    index = {j: i for i, j in enumerate(joints)}
    out = []
    for j in joints:
        p = parents[j]
        if p < 0:
            out.append(-1)
        elif p in index:
            out.append(index[p])
        else:
            raise ValueError(f"parent {p} of joint {j} is not in the subset")
    return out


def imu_graph():
    """Fig. 3c: the pelvis sensor is the root, the five other sensors hang from it."""
    root = S.IMU_JOINTS.index(0)
    return Graph("imu6", [-1 if i == root else root for i in range(len(S.IMU_JOINTS))])


def trunk_graph():
    return Graph("trunk16", _sub_parents(S.TRUNK_JOINTS))


def smpl_graph():
    return Graph("smpl24", S.PARENTS)


# Where the six sensors sit among the 16 trunk nodes (R_p's inertial branch; zeros elsewhere).
TRUNK_IMU_NODES = tuple(S.TRUNK_JOINTS.index(j) for j in S.IMU_JOINTS)
IMU_ROOT_NODE = S.IMU_JOINTS.index(0)
