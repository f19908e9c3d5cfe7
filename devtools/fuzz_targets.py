"""Fuzz targets: every parser and decoder, the seed inputs they start from, and the mutations applied.

Shared by the fixed-seed hypothesis tests (tests/core/test_fuzz_*.py) and the long run
(`python -m gaip_blender fuzz`). A target takes bytes and feeds them to one reader the way a user's
file (or a serial port) would. The rule it checks: a reader may raise only the project's documented
errors (gaip_blender.errors.GaipError subclasses) and they must carry a message; decoders must never
raise and every sample they emit must be finite with a unit quaternion. Anything else is a finding.

Mutations are plain tuples (op, a, b, c) with a, b in [0, 1) and c in 0..255, so hypothesis can draw
and shrink them and the long run can draw them from a seeded random.Random: same ops, same bytes.
"""
import json
import pickle
import struct
import tempfile
import traceback
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import GaipError

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "fixtures"
FINDINGS_DIR = FIXTURES / "fuzz"

TOKENS = [b"nan", b"inf", b"-inf", b"1e309", b"-1e309", b"", b"0", b"-1", b"1e-320", b"99999999999999999999",
          b"0x10", b"a", b"{", b"}", b"-0", b"3.5", b"1000000000", b"-2147483649", b"\x00", b"\xff\xfe",
          b"End Site", b"ROOT", b"JOINT", b"CHANNELS 7", b"OFFSET", b":units", b"begin", b"end", b"null",
          b"[]", b"{}", b"\"\"", b"true", b"<!--", b"]]>", b"&amp;", b"\r\n", b"#", b"*00", b"$GAIP,"]
N_OPS = 9


class Finding(Exception):
    """A reader broke its contract (wrong exception type, no message, bad sample)."""


@dataclass
class Target:
    name: str
    suffix: str        # file extension the input is written with ("" for stream decoders)
    text: bool         # token-level mutations make sense
    seeds: object      # callable -> list[bytes]
    run: object        # callable(data: bytes, workdir: Path) -> None; raises Finding or a GaipError
    fix: object = None  # callable(bytes) -> bytes applied after mutation (e.g. recompute CRCs)

    def check(self, data, workdir):
        """Run the target; None if the contract held, else (signature, description) of the finding.
        The signature (exception type + innermost project frame) groups repeats of one bug."""
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # NaN arithmetic on garbage input is expected
                self.run(data, Path(workdir))
        except GaipError as exc:
            if not str(exc).strip():
                return f"{type(exc).__name__} without a message", repr(exc)
            return None
        except Finding as exc:
            return f"Finding at {_where(exc)}: {str(exc)[:60]}", str(exc)
        except Exception as exc:  # noqa: BLE001 - any other type is exactly what we are looking for
            return f"{type(exc).__name__} at {_where(exc)}", f"{type(exc).__name__}: {str(exc)[:300]}"
        return None


def _where(exc):
    """file:line of the innermost traceback frame inside the product (gaip_blender/ or mocap_data/, not
    this module)."""
    here = Path(__file__).resolve()
    best = "?"
    for frame, line in traceback.walk_tb(exc.__traceback__):
        f = Path(frame.f_code.co_filename).resolve()
        if f != here and any((ROOT / d) in f.parents for d in ("gaip_blender", "mocap_data")):
            best = f"{f.relative_to(ROOT).as_posix()}:{line}"
    return best


# ---------------------------------------------------------------- mutations
def apply_mutations(data, ops, text=False, others=()):
    """Apply mutation ops to bytes. others: further seeds to splice from."""
    b = bytearray(data)
    for op, a, p, c in ops:
        n = len(b)
        i = int(a * (n + 1)) if n else 0
        if op == 0 and n:                       # xor a byte
            b[min(i, n - 1)] ^= (c or 1)
        elif op == 1 and n:                     # set a byte to an interesting value
            b[min(i, n - 1)] = (0, 0xFF, 0x7F, 0x80, 0x20, 0x0A, 0x2C, 0x24)[c % 8]
        elif op == 2 and n:                     # delete a range
            del b[i:i + 1 + int(p * min(64, n))]
        elif op == 3:                           # insert bytes
            b[i:i] = bytes([(c * (k + 7)) & 0xFF for k in range(1 + int(p * 16))])
        elif op == 4 and n:                     # duplicate a range elsewhere
            j = int(p * n)
            b[i:i] = b[j:j + 1 + c]
        elif op == 5:                           # truncate
            del b[int(p * n):]
        elif op == 6 and text:                  # replace a token with an interesting one
            _replace_token(b, a, TOKENS[c % len(TOKENS)])
        elif op == 7 and text and n:            # duplicate or drop a line
            _line_op(b, a, p < 0.5)
        elif op == 8 and others:                # splice another seed
            o = others[c % len(others)]
            j = int(p * len(o))
            b[i:] = o[j:]
    return bytes(b)


def _replace_token(b, a, tok):
    n = len(b)
    if not n:
        b[:] = tok
        return
    i = min(int(a * n), n - 1)
    sep = b" \t\r\n,;:=<>\"'"
    s = i
    while s > 0 and b[s - 1] not in sep:
        s -= 1
    e = i
    while e < n and b[e] not in sep:
        e += 1
    b[s:e] = tok


def _line_op(b, a, dup):
    lines = bytes(b).split(b"\n")
    k = min(int(a * len(lines)), len(lines) - 1)
    if dup:
        lines.insert(k, lines[k])
    else:
        del lines[k]
    b[:] = b"\n".join(lines)


def random_ops(rng, max_ops=6):
    """ops for the long run, from a random.Random."""
    return [(rng.randrange(N_OPS), rng.random(), rng.random(), rng.randrange(256))
            for _ in range(rng.randint(1, max_ops))]


# ---------------------------------------------------------------- helpers
def _write(workdir, name, data):
    p = Path(workdir) / name
    p.write_bytes(data)
    return p


def _check_recording(rec):
    """What load_imu_file promises about a recording it returns."""
    t = len(rec)
    if rec.acc.shape != (t, 6, 3) or rec.valid.shape != (t, 6):
        raise Finding(f"recording shapes acc {rec.acc.shape} valid {rec.valid.shape}")
    if rec.ori is not None and np.shape(rec.ori) != (t, 6, 3, 3):
        raise Finding(f"recording ori shape {np.shape(rec.ori)}")
    if not (np.isfinite(rec.fps) and rec.fps > 0):
        raise Finding(f"recording fps {rec.fps}")
    if len(rec.mapping) != 6:
        raise Finding(f"mapping has {len(rec.mapping)} lines")


def _rng_rot(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ---------------------------------------------------------------- take file
def take_seeds():
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
    from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration

    rng = np.random.default_rng(0)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, gt in enumerate((False, True)):
            p = Path(tmp) / f"seed{k}.gtake"
            with TakeWriter(p, 60, IMU_NAMES, calibration=identity_calibration(6), metadata={"name": "seed"},
                            ground_truth=gt, fsync_interval=0) as w:
                for t in range(6):
                    extra = {}
                    if gt:
                        extra = dict(gt_pose=np.tile(np.eye(3), (24, 1, 1)), gt_trans=np.zeros(3))
                    w.append(t / 60, _rng_rot(rng, 6), rng.normal(size=(6, 3)),
                             valid=rng.random(6) > 0.2, **extra)
                    if t == 3:
                        w.update_calibration(identity_calibration(6))
                w.add_metadata({"subject": "x"})
            out.append(p.read_bytes())
    return out


def fix_take_crcs(data):
    """Recompute the header CRC and every record's CRC, so mutations reach the JSON and the fields."""
    from gaip_mocap.gaip_blender.takefile import MAGIC, _PREFIX

    b = bytearray(data)
    if len(b) < _PREFIX or bytes(b[:len(MAGIC)]) != MAGIC:
        return bytes(b)
    hlen = struct.unpack_from("<I", b, len(MAGIC) + 4)[0]
    end = _PREFIX + hlen
    if len(b) < end + 4:
        return bytes(b)
    struct.pack_into("<I", b, end, zlib.crc32(b[_PREFIX:end]))
    try:
        size = int(json.loads(b[_PREFIX:end].decode("utf-8")).get("record_size"))
    except Exception:  # noqa: BLE001 - a broken header is left to the reader
        return bytes(b)
    if not 4 < size < 1 << 16:
        return bytes(b)
    for s in range(end + 4, len(b) - size + 1, size):
        struct.pack_into("<I", b, s + size - 4, zlib.crc32(b[s:s + size - 4]))
    return bytes(b)


def run_take(data, workdir):
    from gaip_mocap.gaip_blender.importers import load_imu_file
    from gaip_mocap.gaip_blender.takefile import read_take

    p = _write(workdir, "fuzz.gtake", data)
    take = read_take(p)
    n = len(take)
    if take.quat.shape[0] != n or take.valid.shape[0] != n:
        raise Finding("take arrays disagree in length")
    _check_recording(load_imu_file(p))


# ---------------------------------------------------------------- DIP pickle
def dip_seeds():
    rng = np.random.default_rng(1)
    dip = {"imu_ori": np.tile(np.eye(3), (4, 17, 1, 1)), "imu_acc": rng.normal(size=(4, 17, 3)),
           "gt": rng.normal(size=(4, 72)) * 0.1}
    dip["imu_acc"][1, 3] = np.nan
    tc = {"ori": np.tile(np.eye(3, dtype=np.float32), (3, 6, 1, 1)), "acc": np.zeros((3, 6, 3), np.float32)}
    odd = {"imu_ori": np.zeros((0, 17, 3, 3)), "imu_acc": np.zeros((0, 17, 3)), "gt": np.zeros((0, 72))}
    flat = {"ori": np.ones((2, 6, 9), np.float16), "acc": np.ones((2, 18), np.int32), "gt": [1, 2.0, "x"]}
    return [pickle.dumps(dip, protocol=2), pickle.dumps(tc, protocol=4), pickle.dumps(dip, protocol=0),
            pickle.dumps(odd, protocol=4), pickle.dumps(flat, protocol=4)]


def run_dip(data, workdir):
    from gaip_mocap.gaip_blender.importers import load_imu_file

    _check_recording(load_imu_file(_write(workdir, "fuzz.pkl", data)))


# ---------------------------------------------------------------- MVNX
MVNX_SEGMENTS = ["Pelvis", "T8", "Head", "RightForeArm", "LeftForeArm", "RightLowerLeg", "LeftLowerLeg"]


def _fmt(arr):
    return " ".join(f"{v:.6g}" for v in np.ravel(arr))


def mvnx_seed(n=3):
    rng = np.random.default_rng(2)
    g = len(MVNX_SEGMENTS)
    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<mvnx version="4" xmlns="http://www.xsens.com/mvn/mvnx">',
           '<subject label="s" frameRate="60" segmentCount="7">', "<segments>"]
    out += [f'<segment label="{s}" id="{i + 1}"/>' for i, s in enumerate(MVNX_SEGMENTS)]
    out += ["</segments>", "<sensors>"] + [f'<sensor label="{s}"/>' for s in MVNX_SEGMENTS] + ["</sensors>"]
    out += ["<frames>", f'<frame time="0" index="" type="tpose"><orientation>{_fmt(np.tile([1, 0, 0, 0], g))}'
            "</orientation></frame>"]
    for t in range(n):
        out.append(f'<frame time="{t * 17}" index="{t}" type="normal"><orientation>{_fmt(_rng_rot(rng, g))}'
                   f"</orientation><sensorFreeAcceleration>{_fmt(rng.normal(size=(g, 3)))}</sensorFreeAcceleration>"
                   f"<sensorOrientation>{_fmt(_rng_rot(rng, g))}</sensorOrientation></frame>")
    out += ["</frames>", "</subject>", "</mvnx>"]
    return "\n".join(out).encode("utf-8")


def run_mvnx(data, workdir):
    from gaip_mocap.gaip_blender.importers import load_imu_file

    _check_recording(load_imu_file(_write(workdir, "fuzz.mvnx", data)))


# ---------------------------------------------------------------- CSV
def csv_seeds():
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES

    rng = np.random.default_rng(3)
    head = ["time"] + [f"{s}_{f}" for s in IMU_NAMES for f in ("qw", "qx", "qy", "qz", "ax", "ay", "az", "valid")]
    rows = []
    for t in range(4):
        q, a = _rng_rot(rng, 6), rng.normal(size=(6, 3))
        cells = [f"{t / 60:.5f}"]
        for s in range(6):
            cells += [f"{v:.5f}" for v in q[s]] + [f"{v:.4f}" for v in a[s]] + ["1"]
        rows.append(",".join(cells))
    plain = "# fps: 60\n# frame: smpl\n" + ",".join(head) + "\n" + "\n".join(rows) + "\n"
    zup = "# frame: zup\n" + ",".join(head) + "\n" + "\n".join(rows) + "\n"
    return [plain.encode(), zup.encode()]


def run_csv(data, workdir):
    from gaip_mocap.gaip_blender.importers import load_imu_file

    _check_recording(load_imu_file(_write(workdir, "fuzz.csv", data)))


# ---------------------------------------------------------------- motion files
def _short_bvh(path, frames=3):
    lines = path.read_text(encoding="latin-1").splitlines()
    m = next(i for i, ln in enumerate(lines) if ln.strip().upper().startswith("MOTION"))
    head = lines[:m + 1] + [f"Frames: {frames}", lines[m + 2]]
    return ("\n".join(head + lines[m + 3:m + 3 + frames]) + "\n").encode("latin-1")


def bvh_seeds():
    mocap = FIXTURES / "mocap"
    return [_short_bvh(mocap / "cmu-daz_salsa_01_short.bvh"), _short_bvh(mocap / "cmu-cc_002_01_short.bvh")]


def _check_source(src):
    t, j = src.local_rots.shape[:2]
    if len(src.names) != j or src.offsets.shape != (j, 3) or src.root_pos.shape != (t, 3):
        raise Finding("source motion arrays disagree")
    if not (np.isfinite(src.fps) and src.fps > 0):
        raise Finding(f"source fps {src.fps}")


def run_bvh(data, workdir):
    from gaip_mocap.mocap_data.motion.bvh import read_bvh

    _check_source(read_bvh(_write(workdir, "fuzz.bvh", data)))


def run_bvh_retarget(data, workdir):
    """The whole path a user's BVH takes: read, guess the map, retarget, resample."""
    from gaip_mocap.mocap_data.motion import load_smpl_motion

    m = load_smpl_motion(_write(workdir, "fuzz.bvh", data))
    if not np.isfinite(m.local_rots).all() or not np.isfinite(m.trans).all():
        raise Finding("retargeted motion is not finite")


def asf_seed():
    return (FIXTURES / "mocap" / "HDM_bd.asf").read_bytes()


def amc_seed(frames=3):
    lines = (FIXTURES / "mocap" / "HDM_bd_depositFloorR_001_120_short.amc").read_bytes().split(b"\n")
    out, count = [], 0
    for ln in lines:
        if ln.strip().isdigit():
            count += 1
            if count > frames:
                break
        out.append(ln)
    return b"\n".join(out) + b"\n"


def run_asf(data, workdir):
    from gaip_mocap.mocap_data.motion.asfamc import read_amc, read_asf

    asf = read_asf(_write(workdir, "fuzz.asf", data))
    _check_source(read_amc(_write(workdir, "fuzz.amc", amc_seed()), asf))


def run_amc(data, workdir):
    from gaip_mocap.mocap_data.motion.asfamc import read_amc, read_asf

    asf = read_asf(FIXTURES / "mocap" / "HDM_bd.asf")
    _check_source(read_amc(_write(workdir, "fuzz.amc", data), asf))


def expmap_seed(frames=3):
    lines = (FIXTURES / "mocap" / "expmap" / "walking" / "walking_1_short.txt").read_bytes().split(b"\n")
    return b"\n".join(lines[:frames]) + b"\n"


def run_expmap(data, workdir):
    from gaip_mocap.mocap_data.motion.expmap import read_expmap

    _check_source(read_expmap(_write(workdir, "fuzz.txt", data), FIXTURES / "mocap" / "expmap" / "skeleton.json"))


def run_expmap_skeleton(data, workdir):
    from gaip_mocap.mocap_data.motion.expmap import read_expmap

    skel = _write(workdir, "skeleton.json", data)
    _check_source(read_expmap(_write(workdir, "fuzz.txt", expmap_seed()), skel))


def map_seeds():
    from gaip_mocap.mocap_data.motion.maps import MAP_DIR

    return [p.read_bytes() for p in sorted(MAP_DIR.glob("*.json"))[:2]]


def run_map(data, workdir):
    from gaip_mocap.mocap_data.motion.maps import load_map

    smap = load_map(_write(workdir, "fuzz.json", data))
    smap.resolve(list(smap.joints.values()) + ["extra"])


def card_seed():
    card = {"card_version": 1, "name": "gaip", "version": "1.0.0", "onnx_file": "gaip.onnx", "sha256": "0" * 64,
            "opset": 17, "fps": 60, "inputs": {"ori": {"dtype": "float32", "shape": ["B", "T", 6, 3, 3]}},
            "outputs": {"pose": {"dtype": "float32", "shape": ["B", "T", 24, 3, 3]}}}
    return json.dumps(card, indent=1).encode()


def run_card(data, workdir):
    from gaip_mocap.gaip_blender.model_card import load_card

    load_card(_write(workdir, "fuzz_card.json", data))


# ---------------------------------------------------------------- serial decoders
def witmotion_seed():
    from gaip_mocap.gaip_blender.devices import witmotion

    rng = np.random.default_rng(4)
    out = b""
    for k in range(5):
        out += witmotion.encode_sample(_rng_rot(rng, 1)[0], rng.normal(size=3) + [0, 0, 9.8],
                                       quat_order="wxyz" if k % 2 == 0 else "xyzw", angles=k < 4)
    return out


def gaip_seed():
    from gaip_mocap.gaip_blender.devices import gaip_line

    rng = np.random.default_rng(5)
    out = gaip_line.encode_hello(6)
    for k in range(8):
        out += gaip_line.encode_sample(k % 6, 4294967000 + 200 * k, _rng_rot(rng, 1)[0],
                                       rng.normal(size=3) + [0, 0, 9.8])
    return out + gaip_line.encode_status(2, 1)


def hipnuc_seed():
    from gaip_mocap.gaip_blender.devices import hipnuc

    rng = np.random.default_rng(6)
    out = b""
    for k in range(4):
        nodes = [(n, _rng_rot(rng, 1)[0], rng.normal(size=3) + [0, 0, 9.8]) for n in range(6 + k % 3)]
        out += hipnuc.encode_nodes(nodes, "legacy" if k == 3 else "0x62")  # both vendor layouts
    one = hipnuc.encode_nodes([(7, [1, 0, 0, 0], [0, 0, 9.8])])[6:]
    # a tag the vendor's decoder skips, then a known one cut short
    return out + hipnuc.encode_frame(one + b"\x99\x01\x02") + hipnuc.encode_frame(one + b"\x91\x01\x02")


def fix_hipnuc_crcs(data):
    """Recompute the CRC of every plausible frame, so mutations reach the record parser."""
    from gaip_mocap.gaip_blender.devices import hipnuc

    b, i = bytearray(data), 0
    while i + hipnuc.HEADER_LEN <= len(b):
        length = struct.unpack_from("<H", b, i + 2)[0]
        end = i + hipnuc.HEADER_LEN + length
        if bytes(b[i:i + 2]) != hipnuc.SYNC or length > hipnuc.MAX_PAYLOAD or end > len(b):
            i += 1
            continue
        struct.pack_into("<H", b, i + 4, hipnuc.frame_crc(b[i:i + 4], bytes(b[i + hipnuc.HEADER_LEN:end])))
        i = end
    return bytes(b)


def _feed_in_chunks(decoder, data):
    """Feed data in chunk sizes derived from the data itself (deterministic), then check samples."""
    samples, i, k = [], 0, 0
    while i < len(data):
        size = 1 + (data[i] * 31 + k) % 23
        samples += decoder.feed(data[i:i + size], 1.0 + 0.001 * k)
        i += size
        k += 1
    samples += decoder.feed(b"", 2.0)
    for s in samples:
        q, a = np.asarray(s.quat, float), np.asarray(s.acc, float)
        if q.shape != (4,) or a.shape != (3,) or not (np.isfinite(q).all() and np.isfinite(a).all()):
            raise Finding(f"sample not finite or misshapen: quat {q} acc {a}")
        if abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise Finding(f"sample quaternion norm {np.linalg.norm(q)}")
    st = decoder.stats
    if st.samples != len(samples) or min(st.as_dict().values()) < 0:
        raise Finding(f"stats disagree with output: {st.as_dict()} vs {len(samples)} samples")
    return samples


def run_witmotion(data, workdir):
    from gaip_mocap.gaip_blender.devices.witmotion import WitMotionDecoder

    _feed_in_chunks(WitMotionDecoder(), data)


def run_gaip(data, workdir):
    from gaip_mocap.gaip_blender.devices.gaip_line import GaipLineDecoder

    _feed_in_chunks(GaipLineDecoder(), data)


def run_hipnuc(data, workdir):
    from gaip_mocap.gaip_blender.devices.hipnuc import HipnucDecoder

    _feed_in_chunks(HipnucDecoder(), data)


TARGETS = {t.name: t for t in (
    Target("take", ".gtake", True, take_seeds, run_take, fix_take_crcs),
    Target("dip_pkl", ".pkl", False, dip_seeds, run_dip),
    Target("mvnx", ".mvnx", True, lambda: [mvnx_seed()], run_mvnx),
    Target("csv", ".csv", True, csv_seeds, run_csv),
    Target("bvh", ".bvh", True, bvh_seeds, run_bvh),
    Target("bvh_retarget", ".bvh", True, bvh_seeds, run_bvh_retarget),
    Target("asf", ".asf", True, lambda: [asf_seed()], run_asf),
    Target("amc", ".amc", True, lambda: [amc_seed()], run_amc),
    Target("expmap", ".txt", True, lambda: [expmap_seed()], run_expmap),
    Target("expmap_skeleton", ".json", True,
           lambda: [(FIXTURES / "mocap" / "expmap" / "skeleton.json").read_bytes()], run_expmap_skeleton),
    Target("skeleton_map", ".json", True, map_seeds, run_map),
    Target("model_card", ".json", True, lambda: [card_seed()], run_card),
    Target("witmotion", ".bin", False, lambda: [witmotion_seed()], run_witmotion),
    Target("gaip_line", ".txt", True, lambda: [gaip_seed()], run_gaip),
    Target("hipnuc", ".bin", False, lambda: [hipnuc_seed()], run_hipnuc, fix_hipnuc_crcs),
)}

_SEEDS = {}


def seeds(name):
    """Seed inputs of a target (computed once per process)."""
    if name not in _SEEDS:
        _SEEDS[name] = list(TARGETS[name].seeds())
    return _SEEDS[name]


def mutated(name, seed_index, ops, fix=True):
    """The input a (seed, ops) pair gives for a target."""
    t = TARGETS[name]
    s = seeds(name)
    data = apply_mutations(s[seed_index % len(s)], ops, t.text, s)
    return t.fix(data) if (fix and t.fix is not None) else data


def finding_files(name=None):
    """Regression fixtures saved from findings: tests/fixtures/fuzz/<target>/<sha>.<ext>."""
    if not FINDINGS_DIR.is_dir():
        return []
    out = []
    for d in sorted(FINDINGS_DIR.iterdir()):
        if d.is_dir() and d.name in TARGETS and (name is None or d.name == name):
            out += [p for p in sorted(d.iterdir()) if p.is_file() and not p.name.endswith(".txt")]
    return out

