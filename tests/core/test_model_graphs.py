"""Graph builders and the s-GC layer of the GAIP model (models/skeleton_graphs.py, models/sgc.py)."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import skeleton as S
from gaip_mocap.models import skeleton_graphs as G

GRAPHS = [(G.imu_graph, 6), (G.trunk_graph, 16), (G.smpl_graph, 24)]


@pytest.mark.parametrize("make,nodes", GRAPHS)
def test_shapes_and_root(make, nodes):
    g = make()
    assert g.num_nodes == nodes
    masks, d = g.kernels()
    assert masks.shape == (3, nodes, nodes) and d.shape == (nodes,)
    uni, _ = g.kernels(uni=True)
    assert uni.shape == (1, nodes, nodes)
    r = g.distances()
    assert r[g.root] == 0 and (np.delete(r, g.root) > 0).all()
    # every non-root node is one step further from the root than its parent
    for j, p in enumerate(g.parents):
        if p >= 0:
            assert r[j] == r[p] + 1


@pytest.mark.parametrize("make,nodes", GRAPHS)
def test_subsets_partition_neighbourhoods(make, nodes):
    g = make()
    sub = g.subsets()
    neighbourhood = g.adjacency() + np.eye(nodes)
    assert set(np.unique(sub)) <= {0.0, 1.0}
    assert np.array_equal(sub.sum(axis=0), neighbourhood)       # disjoint and covering
    assert np.array_equal(sub[0], np.eye(nodes))                 # self subset = the node itself
    r = g.distances()
    for i in range(nodes):
        for j in np.flatnonzero(sub[1, i]):
            assert r[j] < r[i]                                    # centripetal = towards the root
        for j in np.flatnonzero(sub[2, i]):
            assert r[j] > r[i]
    assert sub[1, g.root].sum() == 0                             # nothing is closer than the root
    assert np.array_equal(sub[1] + sub[2], g.adjacency())


def test_trunk_and_imu_layout_match_the_skeleton():
    trunk = G.trunk_graph()
    for i, j in enumerate(S.TRUNK_JOINTS):
        p = trunk.parents[i]
        assert (p < 0) == (j == 0)
        if p >= 0:
            assert S.TRUNK_JOINTS[p] == S.PARENTS[j]
    assert [S.TRUNK_JOINTS[n] for n in G.TRUNK_IMU_NODES] == list(S.IMU_JOINTS)
    imu = G.imu_graph()
    assert S.IMU_JOINTS[imu.root] == 0 and (imu.distances() <= 1).all()


def test_sgc_layer_is_residual_and_follows_the_graph():
    torch = pytest.importorskip("torch")
    from gaip_mocap.models.sgc import SGC
    g = G.smpl_graph()
    layer = SGC(g, 3)
    x = torch.randn(2, 5, 24, 3)
    assert layer(x).shape == x.shape
    with torch.no_grad():
        layer.proj.weight.zero_()
        layer.proj.bias.zero_()
    assert torch.allclose(layer(x), x)                           # residual path only
    # a signal on one node reaches only its graph neighbours in one layer (offsets are zero)
    layer = SGC(g, 3)
    x = torch.zeros(1, 1, 24, 3)
    x[..., 18, :] = 1.0                                          # left elbow
    with torch.no_grad():
        y = layer(x) - layer(torch.zeros_like(x)) - x             # drop the bias' contribution
    touched = set(np.flatnonzero(y.abs().sum(-1).numpy()[0, 0] > 0))
    assert touched <= {18, 16, 20}
    assert touched  # the kernel is not degenerate
    k = layer.kernel().detach().numpy().reshape(24, 3, 24)
    masks, d = g.kernels()
    assert np.allclose(k, (d[:, None, None] * masks.transpose(1, 0, 2) * d[None, None, :]), atol=1e-6)
