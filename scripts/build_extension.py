"""Build the GAIP Mocap extension zips (one per platform) with Blender's own extension tool.

    python scripts/build_extension.py [--output-dir dist] [--platforms linux-x64 ...] [--offline]

1. Fetch the bundled wheels per platform from the package registry (pip download, CPython 3.11 ABI)
   into wheels/.cache/<platform>/ (kept between runs: a platform whose pins have not changed is
   not fetched again), and copy each into ./wheels. Numpy is left out: Blender ships it.
2. Rewrite the `wheels = [...]` list of blender_manifest.toml (only if it changed).
3. Run `blender_ext.py build --split-platforms` from the bpy wheel, then `blender_ext.py validate`
   and our own content checks on every zip. Exits non-zero with a message on any failure.
"""
import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = ROOT / "blender_manifest.toml"
WHEELS = ROOT / "wheels"
CACHE = WHEELS / ".cache"

# Blender platform -> pip platform tags. Blender 4.2+ needs glibc 2.28 on Linux.
PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_14_0_arm64"],
    "macos-x64": ["macosx_13_0_x86_64"],
}
# onnxruntime stopped publishing Intel-mac wheels after 1.23.2.
ONNXRUNTIME = {"linux-x64": "1.32.0", "windows-x64": "1.32.0", "macos-arm64": "1.32.0", "macos-x64": "1.23.2"}
PYSERIAL = "3.5"
# Exact versions of the dependencies pip resolves (keeps builds reproducible).
CONSTRAINTS = [
    "protobuf==7.37.0", "flatbuffers==25.12.19", "packaging==26.4",
    "coloredlogs==15.0.1", "humanfriendly==10.1", "sympy==1.14.0", "mpmath==1.3.0",
]
BUNDLED_BY_BLENDER = {"numpy"}

# What must never end up in a zip (checked after the build).
FORBIDDEN = [re.compile(p) for p in (
    r"^tests/", r"^docs/", r"^scripts/", r"^\.", r"/\.", r"__pycache__", r"\.pyc$", r"^out/", r"^dist/",
    r"^cache/", r"^runs/", r"^models/.*\.py$", r"^models/.*/", r"^Makefile$", r"^requirements",
)]
MAX_PLAIN_FILE = 5 * 2**20  # anything but a wheel or the ONNX model this big is a leak, not code
REQUIRED = ["blender_manifest.toml", "__init__.py", "gaip_blender/__init__.py", "operators/__init__.py",
            "ui/__init__.py"]


class BuildError(Exception):
    pass


def blender_ext_cli():
    purelib = Path(sysconfig.get_paths()["purelib"])
    found = sorted(purelib.glob("bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise BuildError(f"Blender's extension tool not found under {purelib}/bpy: install bpy "
                         "(requirements.txt) and run this with the project's .venv/bin/python")
    return found[-1]


def requirements(platform):
    return [f"onnxruntime=={ONNXRUNTIME[platform]}", f"pyserial=={PYSERIAL}"]


def fetch_wheels(platform, offline=False):
    """Download (or reuse) the wheels for one platform; returns their paths, numpy excluded."""
    dest = CACHE / platform
    stamp = dest / ".complete"
    spec = "\n".join(requirements(platform) + CONSTRAINTS + PLATFORM_TAGS[platform]) + "\n"
    if not (stamp.exists() and stamp.read_text() == spec):
        if offline:
            raise BuildError(f"no cached wheels for {platform} in {dest} and --offline was given")
        dest.mkdir(parents=True, exist_ok=True)
        constraints = dest / "constraints.txt"
        constraints.write_text("\n".join(CONSTRAINTS) + "\n")
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:",
               "--python-version", "3.11", "--implementation", "cp", "--abi", "cp311",
               "--dest", str(dest), "-c", str(constraints)]
        for tag in PLATFORM_TAGS[platform]:
            cmd += ["--platform", tag]
        print(f"[build] fetching wheels for {platform}", flush=True)
        res = subprocess.run(cmd + requirements(platform), capture_output=True, text=True)
        if res.returncode != 0:
            raise BuildError(f"pip download for {platform} failed:\n{res.stdout}{res.stderr}")
        stamp.write_text(spec)
    wheels = []
    for whl in sorted(dest.glob("*.whl")):
        dist = whl.name.split("-")[0].lower().replace("_", "-")
        if dist not in BUNDLED_BY_BLENDER:
            wheels.append(whl)
    if not any(w.name.startswith("onnxruntime-") for w in wheels):
        raise BuildError(f"no onnxruntime wheel for {platform} in {dest}")
    return wheels


def collect_wheels(platforms, offline=False):
    """Copy every platform's wheels into ./wheels (one copy per file name). Returns sorted names."""
    names = {}
    for platform in platforms:
        for whl in fetch_wheels(platform, offline):
            target = WHEELS / whl.name
            if not target.exists() or target.stat().st_size != whl.stat().st_size:
                shutil.copyfile(whl, target)
            names[whl.name] = target
    return sorted(names)


def manifest_wheels_text(names):
    body = "".join(f'  "./wheels/{n}",\n' for n in names)
    return f"wheels = [\n{body}]"


def write_manifest_wheels(names):
    text = MANIFEST.read_text()
    new, count = re.subn(r"(?ms)^wheels = \[.*?^\]", manifest_wheels_text(names), text)
    if count != 1:
        raise BuildError(f"{MANIFEST}: expected exactly one 'wheels = [...]' block, found {count}")
    if new != text:
        MANIFEST.write_text(new)
        print(f"[build] updated the wheels list in {MANIFEST.name}", flush=True)


def run_cli(cli, *args):
    res = subprocess.run([sys.executable, str(cli), *args], capture_output=True, text=True, cwd=ROOT)
    if res.returncode != 0:
        raise BuildError(f"blender_ext {args[0]} failed ({res.returncode}):\n{res.stdout}{res.stderr}")
    return res.stdout


def check_zip(path, platform):
    """Our own checks on a built zip, beyond Blender's validate. Raises BuildError."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        manifest = zf.read("blender_manifest.toml").decode()
        large = [i.filename for i in zf.infolist() if i.file_size > MAX_PLAIN_FILE
                 and not i.filename.endswith((".whl", ".onnx"))]
    problems = [f"missing {r}" for r in REQUIRED if r not in names]
    problems += [f"should not ship {n}" for n in names if any(p.search(n) for p in FORBIDDEN)]
    problems += [f"unexpectedly large file {n}" for n in large]
    if f'platforms = ["{platform}"]' not in manifest:
        problems.append(f"manifest is not marked for {platform}")
    wheels = [n for n in names if n.endswith(".whl")]
    ort = [w for w in wheels if w.startswith("wheels/onnxruntime-")]
    if len(ort) != 1:
        problems.append(f"expected one onnxruntime wheel, found {ort}")
    for dist in ("pyserial", "protobuf", "flatbuffers", "packaging"):
        if not any(w.startswith(f"wheels/{dist}-") for w in wheels):
            problems.append(f"no {dist} wheel")
    if any(w.startswith("wheels/numpy-") for w in wheels):
        problems.append("ships numpy (Blender bundles it)")
    if problems:
        raise BuildError(f"{path.name}: " + "; ".join(problems))
    return names


def build(output_dir, platforms=None, offline=False):
    """Fetch wheels, write the manifest list, build + validate zips. Returns {platform: zip path}."""
    platforms = list(platforms or PLATFORM_TAGS)
    unknown = sorted(set(platforms) - set(PLATFORM_TAGS))
    if unknown:
        raise BuildError(f"unknown platform(s) {unknown}; choose from {list(PLATFORM_TAGS)}")
    cli = blender_ext_cli()
    WHEELS.mkdir(exist_ok=True)
    # The manifest always lists the wheels of all four platforms (so the committed file is stable);
    # --platforms only limits which zips are kept.
    write_manifest_wheels(collect_wheels(PLATFORM_TAGS, offline))
    output_dir = Path(output_dir).resolve()
    output_dir.mkdir(parents=True, exist_ok=True)
    version = re.search(r'(?m)^version = "([^"]+)"', MANIFEST.read_text()).group(1)
    zips = {p: output_dir / f"gaip_mocap-{version}-{p.replace('-', '_')}.zip" for p in PLATFORM_TAGS}
    for z in zips.values():
        z.unlink(missing_ok=True)
    run_cli(cli, "build", "--source-dir", str(ROOT), "--output-dir", str(output_dir), "--split-platforms")
    out = {}
    for platform, z in zips.items():
        if platform not in platforms:
            z.unlink(missing_ok=True)
            continue
        if not z.exists():
            raise BuildError(f"the build did not produce {z}")
        run_cli(cli, "validate", str(z))
        check_zip(z, platform)
        digest = hashlib.sha256(z.read_bytes()).hexdigest()[:12]
        print(f"[build] {z.relative_to(output_dir.parent) if output_dir.parent in z.parents else z} "
              f"{z.stat().st_size / 2**20:.1f} MiB sha256 {digest}… validated", flush=True)
        out[platform] = z
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--output-dir", default=str(ROOT / "dist"), help="where the zips go (default: dist/)")
    ap.add_argument("--platforms", nargs="+", choices=list(PLATFORM_TAGS), help="keep only these zips")
    ap.add_argument("--offline", action="store_true", help="use cached wheels only, never the registry")
    args = ap.parse_args(argv)
    try:
        build(args.output_dir, args.platforms, args.offline)
    except BuildError as exc:
        print(f"build_extension: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
