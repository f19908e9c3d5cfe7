"""Fixed-seed fuzzing of the IMU file importers: take file, DIP-IMU pickle, MVNX, CSV.

Each example is a seed file with random mutations (byte and token level; take CRCs recomputed so the
mutations reach the header JSON and the records), or a structurally generated file. The contract:
load_imu_file / read_take return a well-formed recording or raise a GaipError with a message, never
anything else. The long run is `python -m gaip_blender fuzz`.
"""
import json
import pickle
import struct
import zlib

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fuzz_support import OPS, assert_contract, check_mutated, fuzz_settings
from gaip_mocap.devtools.fuzz_targets import seeds
from gaip_mocap.gaip_blender.takefile import _PREFIX, MAGIC

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**40, 2**40) | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=8)


@fuzz_settings(150)
@given(st.integers(0, 9), OPS, st.booleans())
def test_take_mutations(seed, ops, fix):
    check_mutated("take", seed, ops, fix)


def _take_with_header(seed, key, value):
    """A seed take whose header key is replaced by value (CRC fixed, so the reader must judge the content)."""
    data = seeds("take")[seed % 2]
    hlen = struct.unpack_from("<I", data, len(MAGIC) + 4)[0]
    header = json.loads(data[_PREFIX:_PREFIX + hlen])
    header[key] = value
    head = json.dumps(header).encode()
    return (MAGIC + struct.pack("<II", 1, len(head)) + head + struct.pack("<I", zlib.crc32(head))
            + data[_PREFIX + hlen + 4:])


@fuzz_settings(120)
@given(st.integers(0, 1), st.sampled_from(["fps", "sensor_labels", "record_size", "record_fields", "calibration",
                                           "metadata", "ground_truth"]), JSON_VALUES)
def test_take_header_values(seed, key, value):
    assert_contract("take", _take_with_header(seed, key, value))


@fuzz_settings(60)
@given(st.integers(0, 1), st.sampled_from(["R_GI", "R_BS", "acc_offset", "method"]), JSON_VALUES)
def test_take_calibration_values(seed, key, value):
    cal = {"method": "x", "R_GI": np.eye(3).tolist(), "R_BS": [np.eye(3).tolist()] * 6, "acc_offset": [[0] * 3] * 6}
    cal[key] = value
    assert_contract("take", _take_with_header(seed, "calibration", cal))


@fuzz_settings(120)
@given(st.integers(0, 9), OPS)
def test_dip_pickle_mutations(seed, ops):
    check_mutated("dip_pkl", seed, ops)


ARRAYS = hnp.arrays(dtype=st.sampled_from([np.float64, np.float32, np.int16, np.uint8, np.bool_, np.complex64]),
                    shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=18),
                    elements=None)
DIP_VALUES = ARRAYS | JSON_VALUES


@fuzz_settings(80)
@given(st.dictionaries(st.sampled_from(["imu_ori", "imu_acc", "gt", "ori", "acc", "other"]), DIP_VALUES,
                       max_size=4), st.sampled_from([0, 2, 4]))
def test_dip_pickle_structures(content, protocol):
    assert_contract("dip_pkl", pickle.dumps(content, protocol=protocol))


PLAUSIBLE = st.tuples(st.integers(0, 3), st.sampled_from([1, 5, 6, 17, 18]),
                      st.sampled_from([(3, 3), (9,), (3,), (4,), ()]))


@fuzz_settings(80)
@given(st.sampled_from([("imu_ori", "imu_acc"), ("ori", "acc")]), PLAUSIBLE, PLAUSIBLE,
       st.one_of(st.none(), st.integers(0, 3)), st.sampled_from([np.float64, np.float32, np.int64]),
       st.sampled_from([np.nan, np.inf, 0.0, 1e300]))
def test_dip_pickle_plausible_shapes(keys, ori_shape, acc_shape, gt_frames, dtype, fill):
    """Arrays of nearly the right shapes (empty, one sensor short, flattened, ...) and odd values."""
    (t1, s1, r1), (t2, s2, r2) = ori_shape, acc_shape
    with np.errstate(invalid="ignore", over="ignore"):
        content = {keys[0]: np.full((t1, s1) + r1, fill).astype(dtype, casting="unsafe"),
                   keys[1]: np.full((t2, s2) + r2, fill).astype(dtype, casting="unsafe")}
    if gt_frames is not None:
        content["gt"] = np.zeros((gt_frames, 72))
    assert_contract("dip_pkl", pickle.dumps(content, protocol=4))


@fuzz_settings(100)
@given(st.integers(0, 9), OPS)
def test_mvnx_mutations(seed, ops):
    check_mutated("mvnx", seed, ops)


@fuzz_settings(120)
@given(st.integers(0, 9), OPS)
def test_csv_mutations(seed, ops):
    check_mutated("csv", seed, ops)


def test_seeds_are_valid_files():
    """The fuzzers start from files the readers accept (otherwise they would fuzz only the error path)."""
    from gaip_mocap.devtools.fuzz_targets import TARGETS
    from fuzz_support import WORKDIR
    for name in ("take", "mvnx", "csv"):
        for data in seeds(name):
            TARGETS[name].run(data, WORKDIR)
    for data in seeds("dip_pkl")[:3]:
        TARGETS["dip_pkl"].run(data, WORKDIR)


def _billion_laughs():
    ents = "".join(f'<!ENTITY l{i} "{("&l%d;" % (i - 1)) * 10}">' for i in range(1, 10))
    return ('<?xml version="1.0"?>\n<!DOCTYPE m [<!ENTITY l0 "lololololol">' + ents + ']>\n'
            '<mvnx><subject frameRate="60"><sensors><sensor label="&l9;"/></sensors></subject></mvnx>').encode()


def test_mvnx_entity_expansion_bomb_is_refused_quickly(tmp_path):
    import time
    import tracemalloc

    tracemalloc.start()
    t0 = time.perf_counter()
    assert_contract("mvnx", _billion_laughs())
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert time.perf_counter() - t0 < 2.0 and peak < 50e6


def test_mvnx_external_entities_are_never_read(tmp_path):
    from gaip_mocap.gaip_blender.errors import InputError
    from gaip_mocap.gaip_blender.importers import load_imu_file

    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-CONTENT")
    for where in ('<sensor label="&e;"/>', '<sensor label="x"/></sensors><frames><frame type="normal">'
                  '<sensorOrientation>&e;</sensorOrientation></frame></frames><sensors>'):
        doc = (f'<?xml version="1.0"?>\n<!DOCTYPE m [<!ENTITY e SYSTEM "file://{secret}">]>\n'
               f'<mvnx><subject frameRate="60"><sensors>{where}</sensors></subject></mvnx>')
        p = tmp_path / "xxe.mvnx"
        p.write_text(doc)
        try:
            load_imu_file(p)
        except InputError as exc:
            assert "TOP-SECRET" not in str(exc)
        else:
            raise AssertionError("an MVNX with an external entity was accepted")
