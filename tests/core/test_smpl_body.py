"""SMPL body from a user's model file (SYNTHETIC test data of SMPL's layout; no SMPL data shipped):
.npz and plain-array .pkl read alike through safe loaders, shapes move the joints by the regressor,
a chumpy pickle is refused with advice, bad arrays are errors naming the key, and the mesh metric
takes the same files."""
import pickle

import numpy as np
import pytest

from smpl_synthetic import synthetic_smpl_arrays, write_npz, write_pkl
from gaip_mocap.mocap_data import metrics
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
from gaip_mocap.gaip_blender.skeleton import PARENTS
from gaip_mocap.gaip_blender.skeleton import rest_joints
from gaip_mocap.gaip_blender.smpl_body import load_smpl_body, shaped
from gaip_mocap.mocap_data.smpl_mesh import smpl_model
from gaip_mocap.mocap_data.smpl_mesh import load_smpl_model, skin


@pytest.fixture
def arrays():
    return synthetic_smpl_arrays(1)


def test_npz_and_pkl_give_the_same_body(tmp_path, arrays):
    a = load_smpl_body(write_npz(tmp_path / "m.npz", arrays))
    b = load_smpl_body(write_pkl(tmp_path / "m.pkl", arrays))
    for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "faces"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert a.num_betas == 10


def test_shape_parameters_move_vertices_and_joints_through_the_regressor(tmp_path, arrays):
    body = load_smpl_body(write_npz(tmp_path / "m.npz", arrays))
    v0, j0 = shaped(body)
    assert np.abs(j0 - rest_joints()).max() < 1e-12  # the synthetic regressor averages around the joints
    betas = np.linspace(-2, 2, 10)
    v, j = shaped(body, betas)
    assert np.allclose(v, arrays["v_template"] + np.einsum("vcb,b->vc", arrays["shapedirs"], betas))
    assert np.allclose(j, arrays["J_regressor"] @ v)
    assert np.abs(j - j0).max() > 0.01
    v3, _ = shaped(body, betas[:3])  # fewer betas: the first components only
    assert np.allclose(v3, arrays["v_template"] + arrays["shapedirs"][:, :, :3] @ betas[:3])
    with pytest.raises(InputError, match="11 shape parameters"):
        shaped(body, np.ones(11))


def test_skinning_of_the_shaped_body_is_linear_blend_skinning(tmp_path, arrays):
    body = load_smpl_body(write_npz(tmp_path / "m.npz", arrays))
    betas = np.full(10, 1.5)
    model = smpl_model(body, betas, pose_blend_shapes=False)
    rng = np.random.default_rng(4)
    local = axis_angle_to_matrix(rng.normal(scale=0.5, size=(2, 24, 3)))
    verts, joints = skin(model, local)
    # reference: per joint, x -> G_j (x - J_j) + p_j, blended by the weights (shaped rest joints J)
    v, jr = shaped(body, betas)
    glob, p = np.zeros((2, 24, 3, 3)), np.zeros((2, 24, 3))
    for k, par in enumerate(PARENTS):
        glob[:, k] = local[:, k] if par < 0 else glob[:, par] @ local[:, k]
        p[:, k] = jr[0] if par < 0 else p[:, par] + np.einsum("tij,j->ti", glob[:, par], jr[k] - jr[par])
    want = np.einsum("vj,tjvc->tvc", body.weights,
                     np.einsum("tjik,vk->tjvi", glob, v) + (p - np.einsum("tjik,jk->tji", glob, jr))[:, :, None])
    assert np.abs(verts - want).max() < 1e-10
    assert np.abs(joints - p).max() < 1e-10


def test_mesh_metric_reads_npz_and_pkl_alike(tmp_path, arrays):
    rng = np.random.default_rng(2)
    gt = axis_angle_to_matrix(rng.normal(scale=0.4, size=(3, 24, 3)))
    pred = axis_angle_to_matrix(rng.normal(scale=0.4, size=(3, 24, 3)))
    a = metrics.mesh_error(pred, gt, write_npz(tmp_path / "m.npz", arrays))
    b = metrics.mesh_error(pred, gt, write_pkl(tmp_path / "m.pkl", arrays))
    assert a is not None and a > 0 and a == pytest.approx(b, rel=1e-12)
    assert metrics.mesh_error(gt, gt, load_smpl_model(tmp_path / "m.pkl")) == pytest.approx(0, abs=1e-12)


def test_chumpy_pickle_is_refused_without_running_anything(tmp_path):
    # GLOBAL chumpy.ch Ch, then build an object: what an original SMPL .pkl does
    data = b"\x80\x02}q\x00X\n\x00\x00\x00v_templateq\x01cchumpy.ch\nCh\nq\x02)\x81q\x03s."
    path = tmp_path / "basicModel_neutral.pkl"
    path.write_bytes(data)
    with pytest.raises(InputError, match=r"chumpy\.ch\.Ch.*convert the file to \.npz"):
        load_smpl_body(path)


@pytest.mark.parametrize("key, value, match", [
    ("weights", None, "lacks a key"),
    ("f", np.array([[0, 1, 10 ** 6]]), "face indices"),
    ("J_regressor", np.zeros((23, 5)), "expected"),
    ("kintree_table", np.array([[0] * 24, list(range(24))]), "24-joint tree"),
    ("v_template", np.full((3, 3), np.nan), "shape|NaN|vertices"),
    ("shapedirs", np.zeros((2, 3, 10)), "expected"),
])
def test_bad_arrays_name_the_key(tmp_path, arrays, key, value, match):
    if value is None:
        del arrays[key]
    else:
        arrays[key] = value
    with pytest.raises(InputError, match=match) as err:
        load_smpl_body(write_npz(tmp_path / "m.npz", arrays))
    assert "m.npz" in str(err.value)


def test_other_files_are_clear_errors(tmp_path, arrays):
    with pytest.raises(InputError, match="not found"):
        load_smpl_body(tmp_path / "missing.npz")
    (tmp_path / "m.obj").write_text("v 0 0 0\n")
    with pytest.raises(InputError, match=".npz or .pkl"):
        load_smpl_body(tmp_path / "m.obj")
    (tmp_path / "list.pkl").write_bytes(pickle.dumps([1, 2], protocol=2))
    with pytest.raises(InputError, match="dict of arrays"):
        load_smpl_body(tmp_path / "list.pkl")
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04junk")
    with pytest.raises(InputError, match="cannot read"):
        load_smpl_body(tmp_path / "junk.npz")
    with pytest.raises(InputError, match="cannot read"):  # the metric's loader too (was a raw BadZipFile)
        load_smpl_model(tmp_path / "junk.npz")
