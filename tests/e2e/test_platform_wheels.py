"""Each per-platform extension zip carries the right wheels: the ones its manifest lists and no
others, one onnxruntime wheel of the version and platform tag meant for that platform (its native
module really built for that OS and CPU), pyserial, and only wheels whose platform tags fit.

Reuses dist/*.zip when they are newer than every file they ship; otherwise builds the four zips
into a temporary folder (seconds when the wheel cache wheels/.cache is there)."""
import importlib.util
import io
import re
import tomllib
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")  # the build uses Blender's extension tool from the bpy wheel

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.e2e]
SHIPPED = ("__init__.py", "blender_manifest.toml", "gaip_blender", "operators", "ui", "models")

# Blender platform -> (what a binary wheel's platform tag must contain, native module magic + CPU)
PLATFORM_RULES = {
    "linux-x64": (("manylinux", "x86_64"), "elf-x86_64"),
    "windows-x64": (("win_amd64",), "pe-amd64"),
    "macos-arm64": (("macosx", ("arm64", "universal2")), "macho-arm64"),
    "macos-x64": (("macosx", ("x86_64", "universal2")), "macho-x86_64"),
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


def platform_fits(plat_tags, rule):
    if plat_tags == {"any"}:
        return True
    for tag in plat_tags:
        if all((any(w in tag for w in want) if isinstance(want, tuple) else want in tag) for want in rule):
            return True
    return False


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
        assert "pyserial" in dists and "numpy" not in dists
        ort = [w for w, t in tags.items() if t[0] == "onnxruntime"]
        assert len(ort) == 1
        assert tags[ort[0]][1] == build.ONNXRUNTIME[platform]
        for w, (dist, version, py, abi, plat) in tags.items():
            assert platform_fits(plat, rule), f"{w}: platform tags {plat} do not fit {platform}"
            assert py & {"cp311", "py3", "cp310"} and abi & {"cp311", "abi3", "none"}, f"{w}: not for CPython 3.11"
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
