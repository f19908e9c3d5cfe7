"""Each per-platform extension zip carries the right wheels: the ones its manifest lists and no
others, one onnxruntime wheel of the version and platform tag meant for that platform (its native
module really built for that OS and CPU), pyserial, nothing else (onnxruntime's other declared
dependencies are not needed at run time), and only wheels whose platform tags fit.

The Linux zip's onnxruntime wheel is the stock one trimmed (scripts/build_extension.py
`trim_wheel`): labelled `+gaip.trim1`, its RECORD true to its contents, byte-identical to the stock
wheel but for the dropped C API library and the .dist-info, and pip installs it without complaint.

And the Linux zip's wheels are enough: in a clean venv with only numpy (which Blender ships) and
those wheels, installed with --no-deps from the files, onnxruntime runs the shipped model and
imports none of its other declared dependencies.

Reuses dist/*.zip when they are newer than every file they ship; otherwise builds the four zips
into a temporary folder (seconds when the wheel cache wheels/.cache is there)."""
import base64
import csv
import hashlib
import importlib.util
import io
import json
import platform as host
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")  # the build uses Blender's extension tool from the bpy wheel

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.e2e]
# What the zips are built from (a missing one is skipped): dist/ zips older than any of it are rebuilt.
SHIPPED = ("__init__.py", "blender_manifest.toml", "gaip_blender", "blender", "operators", "ui", "models",
           "scripts/build_extension.py")
NUMPY = "1.26.4"  # the numpy the runtime check installs beside the wheels (Blender 4.2 LTS ships it)

# Blender platform -> (the platform tag a binary wheel must have, native module magic + CPU)
PLATFORM_RULES = {
    "linux-x64": (r"manylinux(1|2010|2014|_\d+_\d+)_x86_64", "elf-x86_64"),
    "windows-x64": (r"win_amd64", "pe-amd64"),
    "macos-arm64": (r"macosx_\d+_\d+_(arm64|universal2)", "macho-arm64"),
    "macos-x64": (r"macosx_\d+_\d+_(x86_64|universal2)", "macho-x86_64"),
}


def load_build_script():
    spec = importlib.util.spec_from_file_location("build_extension", ROOT / "scripts" / "build_extension.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def newest_shipped_mtime():
    newest = 0.0
    for name in SHIPPED:
        p = ROOT / name
        if not p.exists():
            continue
        files = [p] if p.is_file() else [f for f in p.rglob("*") if f.is_file() and "__pycache__" not in f.parts]
        newest = max([newest] + [f.stat().st_mtime for f in files])
    return newest


@pytest.fixture(scope="module")
def zips(tmp_path_factory):
    build = load_build_script()
    version = re.search(r'(?m)^version = "([^"]+)"', (ROOT / "blender_manifest.toml").read_text()).group(1)
    dist = {p: ROOT / "dist" / f"gaip_mocap-{version}-{p.replace('-', '_')}.zip" for p in build.PLATFORM_TAGS}
    if all(z.exists() for z in dist.values()) and \
            min(z.stat().st_mtime for z in dist.values()) > newest_shipped_mtime():
        return build, dist
    cached = all((build.CACHE / p / ".complete").exists() for p in build.PLATFORM_TAGS)
    return build, build.build(tmp_path_factory.mktemp("dist"), offline=cached)


def wheel_tags(filename):
    """(distribution, version, python tags, abi tags, platform tags) from a wheel file name."""
    stem = filename[:-len(".whl")]
    parts = stem.split("-")
    dist, version, py, abi, plat = parts[0], parts[1], parts[-3], parts[-2], parts[-1]
    return dist.lower().replace("_", "-"), version, set(py.split(".")), set(abi.split(".")), set(plat.split("."))


def shipped_ort_version(build, platform):
    """The onnxruntime version a platform's zip carries: the pin, with the trim label where trimmed."""
    pin = build.ONNXRUNTIME[platform]
    return f"{pin}+{build.TRIM_LABEL}" if platform in build.TRIMMED else pin


def platform_fits(plat_tags, rule):
    """A pure wheel (platform tag `any`) fits everywhere; a binary one needs a tag of the platform."""
    if plat_tags == {"any"}:
        return True
    return any(re.fullmatch(rule, tag) for tag in plat_tags)


def test_platform_fits_reads_wheel_tags():
    linux, windows = PLATFORM_RULES["linux-x64"][0], PLATFORM_RULES["windows-x64"][0]
    arm, intel = PLATFORM_RULES["macos-arm64"][0], PLATFORM_RULES["macos-x64"][0]
    ort = wheel_tags("onnxruntime-1.32.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl")
    assert ort[:2] == ("onnxruntime", "1.32.0") and ort[4] == {"manylinux_2_27_x86_64", "manylinux_2_28_x86_64"}
    assert platform_fits(ort[4], linux) and not platform_fits(ort[4], windows)
    assert not platform_fits({"manylinux_2_28_aarch64"}, linux) and platform_fits({"manylinux2014_x86_64"}, linux)
    assert platform_fits({"win_amd64"}, windows) and not platform_fits({"win32"}, windows)
    assert platform_fits({"macosx_14_0_arm64"}, arm) and not platform_fits({"macosx_14_0_arm64"}, intel)
    assert platform_fits({"macosx_13_0_x86_64"}, intel) and platform_fits({"macosx_10_9_universal2"}, arm)
    pure = wheel_tags("pyserial-3.5-py2.py3-none-any.whl")
    assert pure[2:] == ({"py2", "py3"}, {"none"}, {"any"}) and all(platform_fits(pure[4], r) for r, _ in
                                                                    PLATFORM_RULES.values())


def native_kind(blob):
    """What a native extension module was built for, from its header."""
    if blob[:4] == b"\x7fELF":
        machine = int.from_bytes(blob[18:20], "little")
        return {0x3E: "elf-x86_64", 0xB7: "elf-aarch64"}.get(machine, f"elf-{machine:#x}")
    if blob[:2] == b"MZ":
        pe = int.from_bytes(blob[0x3C:0x40], "little")
        machine = int.from_bytes(blob[pe + 4:pe + 6], "little")
        return {0x8664: "pe-amd64", 0xAA64: "pe-arm64"}.get(machine, f"pe-{machine:#x}")
    if blob[:4] == b"\xcf\xfa\xed\xfe":
        cpu = int.from_bytes(blob[4:8], "little")
        return {0x01000007: "macho-x86_64", 0x0100000C: "macho-arm64"}.get(cpu, f"macho-{cpu:#x}")
    return "unknown"


@pytest.mark.parametrize("platform", list(PLATFORM_RULES))
def test_zip_wheels_match_its_manifest_and_platform(zips, platform):
    build, paths = zips
    path = paths[platform]
    rule, native = PLATFORM_RULES[platform]
    with zipfile.ZipFile(path) as zf:
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
        present = sorted(n for n in zf.namelist() if n.startswith("wheels/") and n.endswith(".whl"))
        # A split-platform build keeps the source lists and writes the zip's own in [build.generated],
        # which is what Blender reads for this zip.
        generated = manifest.get("build", {}).get("generated", {})
        assert generated.get("platforms") == [platform]
        assert set(generated["wheels"]) <= set(manifest["wheels"])
        listed = sorted(w.removeprefix("./") for w in generated["wheels"])
        assert listed == present, f"manifest lists {sorted(set(listed) ^ set(present))} differently"
        tags = {w: wheel_tags(Path(w).name) for w in present}
        dists = [t[0] for t in tags.values()]
        assert len(dists) == len(set(dists)), f"a distribution twice: {dists}"
        assert sorted(dists) == sorted(build.RUNTIME_DISTS) == ["onnxruntime", "pyserial"], dists
        ort = [w for w, t in tags.items() if t[0] == "onnxruntime"]
        assert len(ort) == 1
        assert tags[ort[0]][1] == shipped_ort_version(build, platform)
        assert build.TRIMMED.keys() == {"linux-x64"}  # the only platform whose trimming was verified
        for w, (dist, version, py, abi, plat) in tags.items():
            assert platform_fits(plat, rule), f"{w}: platform tags {plat} do not fit {platform}"
            assert py & {"cp311", "py3", "cp310"} and abi & {"cp311", "abi3", "none"}, f"{w}: not for CPython 3.11"
            if plat == {"any"}:
                assert "py3" in py and abi == {"none"}, f"{w}: a pure wheel should be py3-none-any"
        for w in present:  # each wheel is a real, unmodified-looking wheel of the name it claims
            with zipfile.ZipFile(io.BytesIO(zf.read(w))) as whl:
                names = whl.namelist()
                dist, version = tags[w][0], tags[w][1]
                info = next(n for n in names if n.endswith(".dist-info/WHEEL"))
                meta = whl.read(info.replace("/WHEEL", "/METADATA")).decode("utf-8", "replace")
                name = re.search(r"(?m)^Name: *(\S+)", meta).group(1)
                assert re.sub(r"[-_.]+", "-", name).lower() == dist, w
                assert re.search(r"(?m)^Version: *(\S+)", meta).group(1) == version, w
                wheel_tag_lines = re.findall(r"(?m)^Tag: (\S+)", whl.read(info).decode())
                assert any(t.split("-")[2] in tags[w][4] for t in wheel_tag_lines), w
                if dist == "onnxruntime":
                    mod = [n for n in names if re.search(r"onnxruntime/capi/onnxruntime_pybind11_state\.", n)]
                    assert len(mod) == 1, mod
                    assert native_kind(whl.read(mod[0])[:4096]) == native, f"{mod[0]} in {w}"
                if dist == "pyserial":
                    assert "serial/__init__.py" in names


# Runs inside the clean venv (python -I): watches every import, opens the model the way the runtime
# does (gaip_blender.model_card.open_session), runs it once, prints one JSON line.
RUN_MODEL = r'''
import json, sys
model, card_path, deps = sys.argv[1], sys.argv[2], set(json.loads(sys.argv[3]))
tried = []
class Watch:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in deps:
            tried.append(name)
sys.meta_path.insert(0, Watch())
import numpy as np
import onnxruntime as ort
card = json.load(open(card_path))
opts = ort.SessionOptions()
opts.intra_op_num_threads = 1
opts.inter_op_num_threads = 1
opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
sess = ort.InferenceSession(model, sess_options=opts, providers=["CPUExecutionProvider"])
sizes = {"B": 2, "T": 9}
rng = np.random.default_rng(0)
feeds = {}
for i in sess.get_inputs():
    shape = [sizes[d] if isinstance(d, str) else d for d in card["inputs"][i.name]["shape"]]
    x = rng.standard_normal(shape)
    if shape[-2:] == [3, 3]:  # orientations: proper rotation matrices
        x = np.linalg.qr(x)[0]
        x = x * np.sign(np.linalg.det(x))[..., None, None]
    feeds[i.name] = x.astype(card["inputs"][i.name]["dtype"])
names = [o.name for o in sess.get_outputs()]
outs = dict(zip(names, sess.run(None, feeds)))
print("RUN_MODEL " + json.dumps({
    "version": ort.__version__, "file": ort.__file__, "numpy": np.__version__, "tried": tried,
    "outputs": {n: {"shape": list(v.shape), "dtype": str(v.dtype), "finite": bool(np.isfinite(v).all())}
                for n, v in outs.items()},
    "modules": sorted({m.split(".")[0] for m in sys.modules} - set(sys.stdlib_module_names)),
}))
'''

IMPORT_NAMES = {"protobuf": "google"}  # declared dependency -> the top-level module it installs


def declared_dependencies(wheel):
    """onnxruntime's Requires-Dist names (extras included), as top-level module names, numpy left out."""
    with zipfile.ZipFile(wheel) as whl:
        meta = whl.read(next(n for n in whl.namelist() if n.endswith(".dist-info/METADATA"))).decode()
    dists = {re.sub(r"[-_.]+", "-", m).lower() for m in re.findall(r"(?m)^Requires-Dist: *([A-Za-z0-9_.-]+)", meta)}
    return sorted(IMPORT_NAMES.get(d, d.replace("-", "_")) for d in dists - {"numpy"})


def numpy_wheel(build):
    """numpy==NUMPY for CPython 3.11 on this machine, cached in wheels/.cache/venv-check/."""
    dest = build.CACHE / "venv-check"
    found = sorted(dest.glob(f"numpy-{NUMPY}-cp311-*.whl"))
    if not found:
        res = subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--no-deps",
                              "--only-binary=:all:", "--dest", str(dest), f"numpy=={NUMPY}"],
                             capture_output=True, text=True)
        found = sorted(dest.glob(f"numpy-{NUMPY}-cp311-*.whl"))
        if res.returncode != 0 or not found:
            pytest.skip(f"numpy {NUMPY} wheel not cached in {dest} and not downloadable: {res.stderr[-500:]}")
    return found[-1]


@pytest.mark.slow
@pytest.mark.skipif(sys.platform != "linux" or host.machine() != "x86_64" or sys.version_info[:2] != (3, 11),
                    reason="runs the linux-x64 wheels, so needs CPython 3.11 on x86_64 Linux")
def test_linux_zip_wheels_alone_run_the_shipped_model_in_a_clean_venv(zips, tmp_path):
    build, paths = zips
    card_path = ROOT / "models" / "gaip.json"
    card = json.loads(card_path.read_text())
    model = ROOT / "models" / card["onnx_file"]
    wheel_dir = tmp_path / "wheels"
    wheel_dir.mkdir()
    with zipfile.ZipFile(paths["linux-x64"]) as zf:
        bundled = [n for n in zf.namelist() if n.startswith("wheels/") and n.endswith(".whl")]
        for n in bundled:
            (wheel_dir / Path(n).name).write_bytes(zf.read(n))
        assert zf.read(f"models/{card['onnx_file']}") == model.read_bytes()
    wheels = sorted(wheel_dir.glob("*.whl"))
    ort_wheel = next(w for w in wheels if w.name.startswith("onnxruntime-"))
    deps = declared_dependencies(ort_wheel)
    assert {"google", "flatbuffers", "packaging", "sympy"} <= set(deps), deps  # what we rely on not needing
    # A bare venv (no pip, no setuptools); the outer pip installs into it from the files only.
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    res = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
                          "--no-index", "--no-deps", "--no-cache-dir", "--disable-pip-version-check",
                          str(numpy_wheel(build)), *map(str, wheels)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "RECORD" not in res.stdout + res.stderr, res.stdout + res.stderr
    assert ort_wheel.name.startswith(f"onnxruntime-{shipped_ort_version(build, 'linux-x64')}-"), ort_wheel.name
    res = subprocess.run([str(python), "-I", "-c", RUN_MODEL, str(model), str(card_path), json.dumps(deps)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RUN_MODEL ")]
    assert res.returncode == 0 and lines, res.stdout[-3000:] + res.stderr[-3000:]
    got = json.loads(lines[-1][len("RUN_MODEL "):])
    assert got["version"] == build.ONNXRUNTIME["linux-x64"] and got["numpy"] == NUMPY
    assert Path(got["file"]).is_relative_to(venv), got["file"]
    capi = sorted(p.name for p in (Path(got["file"]).parent / "capi").iterdir())
    assert not any(n.startswith("libonnxruntime.so") for n in capi), capi  # it ran on the trimmed wheel
    assert "libonnxruntime_providers_shared.so" in capi, capi
    assert got["tried"] == [], f"onnxruntime tried to import its unshipped dependencies {got['tried']}"
    assert set(got["modules"]) & set(deps) == set(), got["modules"]
    sizes = {"B": 2, "T": 9}
    assert sorted(got["outputs"]) == sorted(card["outputs"])
    for name, spec in card["outputs"].items():
        out = got["outputs"][name]
        assert out["shape"] == [sizes[d] if isinstance(d, str) else d for d in spec["shape"]], (name, out)
        assert out["dtype"] == spec["dtype"] and out["finite"], (name, out)


def record_hash(data):
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def record_problems(wheel):
    """What is wrong with a wheel's RECORD against its contents ([] when every file is listed once
    with its sha256 and size, the RECORD row has neither, and nothing else is listed)."""
    with zipfile.ZipFile(wheel) as zf:
        files = {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()}
    records = [n for n in files if re.fullmatch(r"[^/]+\.dist-info/RECORD", n)]
    if len(records) != 1:
        return [f"RECORD files: {records}"]
    rows = [r for r in csv.reader(io.StringIO(files[records[0]].decode())) if r]
    problems = [f"listed {n} times: {p}" for p, n in
                ((p, sum(r[0] == p for r in rows)) for p in {r[0] for r in rows}) if n != 1]
    problems += [f"not in RECORD: {n}" for n in sorted(set(files) - {r[0] for r in rows})]
    for path, *rest in rows:
        if path == records[0]:
            if rest != ["", ""]:
                problems.append(f"RECORD row should have no hash and size: {rest}")
        elif path not in files:
            problems.append(f"listed but absent: {path}")
        elif rest != [record_hash(files[path]), str(len(files[path]))]:
            problems.append(f"wrong hash or size: {path}")
    return problems


def linux_ort_wheel(paths, dest):
    """The onnxruntime wheel of the Linux zip, written into dest."""
    with zipfile.ZipFile(paths["linux-x64"]) as zf:
        name = next(n for n in zf.namelist() if re.fullmatch(r"wheels/onnxruntime-[^/]+\.whl", n))
        wheel = dest / Path(name).name
        wheel.write_bytes(zf.read(name))
    return wheel


def test_linux_onnxruntime_wheel_is_the_stock_one_trimmed_with_a_true_record(zips, tmp_path):
    build, paths = zips
    wheel = linux_ort_wheel(paths, tmp_path)
    pin = build.ONNXRUNTIME["linux-x64"]
    version = shipped_ort_version(build, "linux-x64")
    assert wheel.name == f"onnxruntime-{version}-cp311-cp311-manylinux_2_28_x86_64.whl"
    assert record_problems(wheel) == []
    dropped = {d.format(version=pin) for d in build.TRIMMED["linux-x64"]}
    info = f"onnxruntime-{version}.dist-info"
    with zipfile.ZipFile(wheel) as zf:
        got = {i.filename: zf.read(i) for i in zf.infolist()}
        stamps = {i.date_time for i in zf.infolist()}
        order = zf.namelist()
    assert stamps == {build.TRIM_DATE_TIME} and order[-1] == f"{info}/RECORD"
    assert not set(got) & dropped and "onnxruntime/capi/libonnxruntime_providers_shared.so" in got
    assert re.search(rf"(?m)^Version: {re.escape(version)}$", got[f"{info}/METADATA"].decode())
    assert b"libonnxruntime.so.%s" % pin.encode() in got[f"{info}/GAIP-TRIMMED"]
    stock = build.CACHE / "linux-x64" / f"onnxruntime-{pin}-cp311-cp311-manylinux_2_28_x86_64.whl"
    if not stock.exists():
        pytest.skip(f"{stock} not cached: cannot compare with the stock wheel")
    with zipfile.ZipFile(stock) as zf:
        ref = {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()}
    ref_info = f"onnxruntime-{pin}.dist-info"
    # Outside .dist-info: exactly the stock files less the dropped ones, byte for byte.
    assert {n: b for n, b in got.items() if not n.startswith(info + "/")} == \
           {n: b for n, b in ref.items() if not n.startswith(ref_info + "/") and n not in dropped}
    assert got[f"{info}/WHEEL"] == ref[f"{ref_info}/WHEEL"]
    for same in ("entry_points.txt", "top_level.txt"):
        assert got[f"{info}/{same}"] == ref[f"{ref_info}/{same}"], same
    assert got[f"{info}/METADATA"].decode() == ref[f"{ref_info}/METADATA"].decode().replace(
        f"\nVersion: {pin}\n", f"\nVersion: {version}\n", 1)
    assert sorted(n.split("/", 1)[1] for n in got if n.startswith(info + "/")) == \
           sorted(["GAIP-TRIMMED"] + [n.split("/", 1)[1] for n in ref if n.startswith(ref_info + "/")])


@pytest.mark.slow
def test_trimming_the_stock_linux_wheel_again_gives_the_same_bytes(zips, tmp_path):
    build, paths = zips
    wheel = linux_ort_wheel(paths, tmp_path)
    pin = build.ONNXRUNTIME["linux-x64"]
    stock = build.CACHE / "linux-x64" / f"onnxruntime-{pin}-cp311-cp311-manylinux_2_28_x86_64.whl"
    if not stock.exists():
        pytest.skip(f"{stock} not cached")
    again_dir = tmp_path / "again"
    again_dir.mkdir()
    again = build.trim_wheel(stock, again_dir, [d.format(version=pin) for d in build.TRIMMED["linux-x64"]])
    assert again.name == wheel.name and again.read_bytes() == wheel.read_bytes()


def test_pip_installs_the_trimmed_wheel_without_record_complaints(zips, tmp_path):
    build, paths = zips
    wheel = linux_ort_wheel(paths, tmp_path)
    target = tmp_path / "site"
    version = shipped_ort_version(build, "linux-x64")
    # Picked by version from a folder, so pip also checks that the file name and METADATA agree.
    res = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--no-compile",
                          "--no-cache-dir", "--disable-pip-version-check", "--target", str(target),
                          "--find-links", str(tmp_path), f"onnxruntime=={version}"],
                         capture_output=True, text=True)
    out = res.stdout + res.stderr
    assert res.returncode == 0 and "RECORD" not in out and "inconsistent" not in out.lower(), out
    record = target / f"onnxruntime-{version}.dist-info" / "RECORD"
    # pip keeps the wheel's hashes for the files it copies: each must match the installed file.
    bad = []
    for path, digest, size in csv.reader(io.StringIO(record.read_text())):
        f = target / path
        if digest and not path.startswith("../"):
            if not f.exists() or [record_hash(f.read_bytes()), str(f.stat().st_size)] != [digest, size]:
                bad.append(path)
    assert bad == []
    # (the console script's row points outside the target, "../../bin/...": pip --target does that)
    res = subprocess.run([sys.executable, "-I", "-c", "import sys; sys.path.insert(0, sys.argv[1]); "
                          "import importlib.metadata as m; d = m.distribution('onnxruntime'); "
                          "print(d.version, all(f.locate().exists() for f in d.files if f.parts[0] != '..'))",
                          str(target)],
                         capture_output=True, text=True)
    assert res.stdout.split() == [version, "True"], res.stdout + res.stderr


def fake_wheel(path, files, version="1.0.0"):
    """A small stock-like wheel (name-version.dist-info with a true RECORD) for trim_wheel's unit test."""
    info = f"pkg-{version}.dist-info"
    files = dict(files, **{f"{info}/METADATA": f"Metadata-Version: 2.1\nName: pkg\nVersion: {version}\n",
                           f"{info}/WHEEL": "Wheel-Version: 1.0\nRoot-Is-Purelib: false\nTag: cp311-cp311-linux_x86_64\n"})
    files = {n: v.encode() if isinstance(v, str) else v for n, v in files.items()}
    rows = "".join(f"{n},{record_hash(b)},{len(b)}\r\n" for n, b in files.items()) + f"{info}/RECORD,,\r\n"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("pkg/", "")
        for n, b in files.items():
            zf.writestr(n, b)
        zf.writestr(f"{info}/RECORD", rows)
    return path


def test_trim_wheel_is_deterministic_and_refuses_what_it_cannot_prove(tmp_path):
    build = load_build_script()
    files = {"pkg/__init__.py": "from . import _ext\n", "pkg/_ext.so": b"\x7fELF needs libc.so.6",
             "pkg/libbig.so.1.0.0": b"\x7fELF" + bytes(1000)}
    src = fake_wheel(tmp_path / "pkg-1.0.0-cp311-cp311-linux_x86_64.whl", files)
    outs = []
    for k in range(2):
        (tmp_path / f"out{k}").mkdir()
        outs.append(build.trim_wheel(src, tmp_path / f"out{k}", ["pkg/libbig.so.1.0.0"], label="t.1"))
    assert outs[0].name == "pkg-1.0.0+t.1-cp311-cp311-linux_x86_64.whl"
    assert outs[0].read_bytes() == outs[1].read_bytes()
    assert record_problems(outs[0]) == []
    with zipfile.ZipFile(outs[0]) as zf:
        names = zf.namelist()
        assert "Version: 1.0.0+t.1\n" in zf.read("pkg-1.0.0+t.1.dist-info/METADATA").decode()
    assert names == ["pkg/__init__.py", "pkg/_ext.so", "pkg-1.0.0+t.1.dist-info/GAIP-TRIMMED",
                     "pkg-1.0.0+t.1.dist-info/METADATA", "pkg-1.0.0+t.1.dist-info/WHEEL",
                     "pkg-1.0.0+t.1.dist-info/RECORD"]

    bad = tmp_path / "bad"
    bad.mkdir()

    def refusal(src_files, drop=("pkg/libbig.so.1.0.0",), corrupt=False):
        w = fake_wheel(bad / "pkg-1.0.0-cp311-cp311-linux_x86_64.whl", src_files)
        if corrupt:  # a file that no longer matches its RECORD row
            with zipfile.ZipFile(w) as zf:
                data = {i.filename: zf.read(i) for i in zf.infolist()}
            data["pkg/__init__.py"] = b"tampered\n"
            with zipfile.ZipFile(w, "w") as zf:
                for n, b in data.items():
                    zf.writestr(n, b)
        with pytest.raises(build.BuildError) as exc:
            build.trim_wheel(w, bad, list(drop))
        return str(exc.value)

    # a file left still names the library (here the extension module: it would be NEEDED)
    assert "name a library to drop" in refusal(dict(files, **{"pkg/_ext.so": b"\x7fELF libbig.so.1"}))
    assert "has no ['pkg/gone.so']" in refusal(files, drop=("pkg/gone.so",))
    assert "do not match their RECORD rows" in refusal(files, corrupt=True)


def test_check_zip_refuses_developer_code_and_unneeded_wheels(tmp_path):
    build = load_build_script()
    good = {"blender_manifest.toml": 'id = "gaip_mocap"\nplatforms = ["linux-x64"]\n', "__init__.py": "",
            "gaip_blender/__init__.py": "", "operators/__init__.py": "", "ui/__init__.py": "",
            "blender/__init__.py": "",
            "models/gaip.onnx": "x", "models/gaip.json": "{}",
            "wheels/onnxruntime-1.32.0-cp311-cp311-manylinux_2_28_x86_64.whl": "",
            "wheels/pyserial-3.5-py2.py3-none-any.whl": ""}

    def problems(extra=(), drop=()):
        path = tmp_path / "t.zip"
        with zipfile.ZipFile(path, "w") as zf:
            for name, text in good.items():
                if name not in drop:
                    zf.writestr(name, text)
            for name in extra:
                zf.writestr(name, "")
        try:
            build.check_zip(path, "linux-x64")
        except build.BuildError as exc:
            return str(exc)
        return ""

    assert problems() == ""
    # (the old developer subpackages of gaip_blender/ spelt in pieces, so a tree-wide rename leaves them)
    old_dev = [f"gaip_blender/{sub}/x.py" for sub in ("commands", "motion")]
    for leak in ["devtools/cli.py", "mocap_data/motion/bvh.py", "gaip_blender/__main__.py", *old_dev,
                 "pyproject.toml", "gaip_mocap_dev.egg-info/PKG-INFO", "examples/a.gtake"]:
        assert f"should not ship {leak}" in problems([leak]), leak
    for wheel in ("wheels/sympy-1.14.0-py3-none-any.whl", "wheels/numpy-1.26.4-cp311-cp311-manylinux2014_x86_64.whl",
                  "wheels/protobuf-7.37.0-cp310-abi3-manylinux2014_x86_64.whl"):
        assert "expected exactly one wheel each of ['onnxruntime', 'pyserial']" in problems([wheel]), wheel
    assert "missing gaip_blender/__init__.py" in problems(drop=["gaip_blender/__init__.py"])
    assert "ships without its card" in problems(drop=["models/gaip.json"])
    if (ROOT / "blender").is_dir():
        assert "missing blender/__init__.py" in problems(drop=["blender/__init__.py"])
