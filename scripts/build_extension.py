"""Build the GAIP Mocap extension zips (one per platform) with Blender's own extension tool.

    python scripts/build_extension.py [--output-dir dist] [--platforms linux-x64 ...] [--offline]

1. Fetch the wheels the runtime needs, per platform, from the package registry
   (`pip download --no-deps`, CPython 3.11 ABI, exact pins): onnxruntime and pyserial, nothing else,
   into wheels/.cache/<platform>/ (kept between runs: a platform whose pins have not changed is
   not fetched again), and copy each into ./wheels (stale wheels there are removed).
   onnxruntime's other declared dependencies are not shipped: `import onnxruntime` and
   InferenceSession.run import none of them; only its optional subpackages do (tools/,
   quantization/, transformers/, backend/: protobuf, flatbuffers, packaging, sympy, and on 1.23.2
   coloredlogs). numpy is the one it needs, and Blender ships numpy.
   tests/e2e/test_platform_wheels.py runs the shipped model with exactly the Linux zip's wheels
   and numpy in a clean venv.
   linux-x64 only: the stock onnxruntime wheel is replaced by a trimmed copy (`trim_wheel`), the
   same wheel less `onnxruntime/capi/libonnxruntime.so.<version>` (the C API library: the Python
   extension module is self-contained and never loads it), under a local version label
   (`onnxruntime-1.32.0+gaip.trim1-…whl`) so it is never mistaken for the stock wheel. Written
   deterministically and cached beside the stock wheel. The other platforms ship stock wheels.
2. Rewrite the `wheels = [...]` list of blender_manifest.toml (only if it changed).
3. Run `blender_ext.py build --split-platforms` from the bpy wheel, then `blender_ext.py validate`
   and our own content checks on every zip. Exits non-zero with a message on any failure.
"""
import argparse
import base64
import csv
import hashlib
import io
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
# The only wheels a zip carries. Both are pinned exactly and fetched with --no-deps, so nothing is
# resolved: the pins below are the whole wheel set (numpy, the one runtime dependency, ships with
# Blender).
RUNTIME_DISTS = ("onnxruntime", "pyserial")

# Files removed from a platform's stock onnxruntime wheel ({version}: its version). Only linux-x64 is
# verified (docs/building.md): the extension module onnxruntime_pybind11_state.so does not list
# libonnxruntime.so as NEEDED, does not name it anywhere, and `import onnxruntime` + InferenceSession
# (CPUExecutionProvider).run never open it (strace, LD_DEBUG=libs); it is the C API library for
# programs linking onnxruntime, 34.8 MB of the 75.7 MB unpacked. libonnxruntime_providers_shared.so
# stays: the extension module dlopens it at import. The other platforms' wheels ship unmodified.
TRIMMED = {"linux-x64": ("onnxruntime/capi/libonnxruntime.so.{version}",)}
# Local version label of a trimmed wheel (PEP 440 `+local`), in its file name, METADATA and .dist-info
# name, so it can never pass for the stock wheel. Bump the number whenever the trimming changes.
TRIM_LABEL = "gaip.trim1"
TRIM_DATE_TIME = (1980, 1, 1, 0, 0, 0)  # every entry of a trimmed wheel: rebuilds are byte-identical

# What must never end up in a zip (checked after the build).
FORBIDDEN = [re.compile(p) for p in (
    r"^tests/", r"^docs/", r"^scripts/", r"^\.", r"/\.", r"__pycache__", r"\.pyc$", r"^out/", r"^dist/",
    r"^cache/", r"^runs/", r"^models/.*\.py$", r"^models/.*/", r"^Makefile$", r"^requirements",
    # developer code: the command line, its commands, the training-data readers, the dev install
    # (gaip_blender's old developer subpackages, moved to devtools/ and mocap_data/, must stay out)
    r"^devtools/", r"^mocap_data/", r"^gaip_blender/__main__\.py$", r"^gaip_blender/(commands|motion)/",
    r"^pyproject\.toml$", r"\.egg-info(/|$)", r"^examples/",
)]
MAX_PLAIN_FILE = 5 * 2**20  # anything but a wheel or the ONNX model this big is a leak, not code
REQUIRED = ["blender_manifest.toml", "__init__.py", "gaip_blender/__init__.py", "operators/__init__.py",
            "ui/__init__.py"]
# Required once the folder exists in the source tree (the Blender helpers moved there from operators/).
REQUIRED_IF_PRESENT = ["blender/__init__.py"]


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


def wheel_dist_version(name):
    """(normalised distribution name, version) from a wheel file name."""
    dist, version = name.split("-")[:2]
    return re.sub(r"[-_.]+", "-", dist).lower(), version


def fetch_wheels(platform, offline=False):
    """Download (or reuse) the wheels for one platform; returns their paths: exactly one wheel per
    requirement, of the pinned version. Other wheels in the cache folder (older pins, dependencies
    an older build fetched) are deleted on a fetch and never returned."""
    dest = CACHE / platform
    stamp = dest / ".complete"
    wanted = {tuple(r.split("==")) for r in requirements(platform)}
    spec = "\n".join(["--no-deps"] + requirements(platform) + PLATFORM_TAGS[platform]) + "\n"
    if not (stamp.exists() and stamp.read_text() == spec):
        if offline:
            raise BuildError(f"no cached wheels for {platform} in {dest} and --offline was given")
        dest.mkdir(parents=True, exist_ok=True)
        stamp.unlink(missing_ok=True)
        (dest / "constraints.txt").unlink(missing_ok=True)  # written by older builds, no longer used
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:",
               "--python-version", "3.11", "--implementation", "cp", "--abi", "cp311", "--dest", str(dest)]
        for tag in PLATFORM_TAGS[platform]:
            cmd += ["--platform", tag]
        print(f"[build] fetching wheels for {platform}", flush=True)
        res = subprocess.run(cmd + requirements(platform), capture_output=True, text=True)
        if res.returncode != 0:
            raise BuildError(f"pip download for {platform} failed:\n{res.stdout}{res.stderr}")
        for stale in dest.glob("*.whl"):  # older pins, or dependencies an older build fetched
            if wheel_dist_version(stale.name) not in wanted:
                stale.unlink()
        stamp.write_text(spec)
    wheels = [w for w in sorted(dest.glob("*.whl")) if wheel_dist_version(w.name) in wanted]
    found = sorted(wheel_dist_version(w.name) for w in wheels)
    if found != sorted(wanted):
        raise BuildError(f"{dest}: expected one wheel each of {sorted(wanted)}, found {found}")
    return wheels


def record_hash(data):
    """A RECORD hash: sha256, urlsafe base64 without padding (the wheel spec)."""
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def trim_wheel(src, dest_dir, drop, label=TRIM_LABEL):
    """Write a copy of wheel `src` into dest_dir without the files `drop` and return its path.

    The copy gets version `<version>+<label>` in its file name, in METADATA and in its .dist-info
    folder name (WHEEL is unchanged); its RECORD lists every file it holds with its sha256 and size
    (the RECORD row itself with neither) and nothing else; a `GAIP-TRIMMED` note in .dist-info says
    what was removed from which wheel. Every other file is byte-identical to the stock one.
    Deterministic: entries sorted (.dist-info last, RECORD last of all), one fixed timestamp,
    Unix modes kept, deflate at the default level. Raises BuildError when the stock wheel does not
    match its own RECORD, a file to drop is missing, or any file left still names a dropped library
    (so it might load it: an ELF NEEDED entry or a dlopen argument is such a string)."""
    src = Path(src)
    dist, version = src.name.split("-")[:2]
    if "+" in version:
        raise BuildError(f"{src.name}: already carries a local version label")
    new_version = f"{version}+{label}"
    with zipfile.ZipFile(src) as zf:
        infos = [i for i in zf.infolist() if not i.is_dir()]
        data = {i.filename: zf.read(i) for i in infos}
    info_dirs = {n.split("/")[0] for n in data if n.split("/")[0].endswith(".dist-info")}
    if len(info_dirs) != 1:
        raise BuildError(f"{src.name}: expected one .dist-info folder, found {sorted(info_dirs)}")
    old_info = info_dirs.pop()
    record_name = f"{old_info}/RECORD"
    rows = {r[0]: r for r in csv.reader(io.StringIO(data[record_name].decode())) if r}
    listed = set(rows) - {record_name}
    if listed != set(data) - {record_name}:
        raise BuildError(f"{src.name}: RECORD and contents differ: {sorted(listed ^ (set(data) - {record_name}))}")
    bad = [n for n in listed if rows[n][1:] != [record_hash(data[n]), str(len(data[n]))]]
    if bad:
        raise BuildError(f"{src.name}: files do not match their RECORD rows: {sorted(bad)}")
    missing = [d for d in drop if d not in data]
    if missing:
        raise BuildError(f"{src.name}: has no {missing} to drop (layout changed? re-verify the trimming)")
    for name in drop:
        del data[name]
    # "libonnxruntime.so.1.32.0" -> b"libonnxruntime.so": catches the SONAME (libonnxruntime.so.1) too
    needles = {Path(d).name.split(".so")[0].encode() + b".so" for d in drop}
    naming = sorted(n for n, b in data.items() if n != record_name and any(x in b for x in needles))
    if naming:
        raise BuildError(f"{src.name}: {naming} name a library to drop ({sorted(needles)}): not trimmed")
    new_info = f"{old_info[:-len('.dist-info')].rsplit('-', 1)[0]}-{new_version}.dist-info"
    metadata, count = re.subn(rf"(?m)^Version: {re.escape(version)}$", f"Version: {new_version}",
                              data[f"{old_info}/METADATA"].decode())
    if count != 1:
        raise BuildError(f"{src.name}: METADATA has no single 'Version: {version}' line")
    data[f"{old_info}/METADATA"] = metadata.encode()
    data[f"{old_info}/GAIP-TRIMMED"] = (
        f"Trimmed by GAIP Mocap's scripts/build_extension.py from {src.name}\n"
        f"(sha256 {hashlib.sha256(src.read_bytes()).hexdigest()}). Removed, never loaded by\n"
        "`import onnxruntime` nor by InferenceSession(..., providers=['CPUExecutionProvider']).run\n"
        "(see the project's docs/building.md):\n"
        + "".join(f"  {d}\n" for d in sorted(drop))
        + "Every other file is the stock one, except METADATA (Version) and RECORD;\n"
          f"the .dist-info folder was renamed from {old_info}.\n").encode()
    del data[record_name]
    modes = {i.filename: i.external_attr >> 16 for i in infos}
    renamed = {}
    for name in data:
        top, _, rest = name.partition("/")
        renamed[f"{new_info}/{rest}" if top == old_info else name] = (data[name], modes.get(name, 0o100644))
    new_record = f"{new_info}/RECORD"
    buf = io.StringIO()
    writer = csv.writer(buf)  # the stock wheel's dialect: excel, \r\n
    order = sorted(renamed, key=lambda n: (n.startswith(new_info + "/"), n))
    writer.writerows([n, record_hash(renamed[n][0]), len(renamed[n][0])] for n in order)
    writer.writerow([new_record, "", ""])
    renamed[new_record] = (buf.getvalue().encode(), modes.get(record_name, 0o100644))
    order.append(new_record)
    plat_tail = src.name.split("-", 2)[2]
    target = Path(dest_dir) / f"{dist}-{new_version}-{plat_tail}"
    partial = target.with_name(target.name + ".partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as out:
        for name in order:
            blob, mode = renamed[name]
            info = zipfile.ZipInfo(name, date_time=TRIM_DATE_TIME)
            info.create_system = 3  # Unix, whatever the build host: the modes below are Unix modes
            info.external_attr = mode << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            out.writestr(info, blob)
    partial.replace(target)
    return target


def platform_wheel(platform, wheel):
    """The wheel a platform's zip ships for a fetched one: itself, or for a platform in TRIMMED its
    onnxruntime wheel trimmed (cached beside it in wheels/.cache/<platform>/, remade when the stock
    wheel, the file list or the label change)."""
    dist, version = wheel_dist_version(wheel.name)
    if platform not in TRIMMED or dist != "onnxruntime":
        return wheel
    drop = tuple(sorted(d.format(version=version) for d in TRIMMED[platform]))
    stamp = wheel.parent / ".trimmed"
    spec = "\n".join([wheel.name, hashlib.sha256(wheel.read_bytes()).hexdigest(), TRIM_LABEL, *drop]) + "\n"
    name = f"onnxruntime-{version}+{TRIM_LABEL}-{wheel.name.split('-', 2)[2]}"
    cached = wheel.parent / name
    if cached.exists() and stamp.exists() and stamp.read_text() == spec:
        return cached
    stamp.unlink(missing_ok=True)
    for old in wheel.parent.glob("onnxruntime-*+*.whl"):  # an older label or pin
        old.unlink()
    print(f"[build] trimming {wheel.name} for {platform} (less {', '.join(drop)})", flush=True)
    made = trim_wheel(wheel, wheel.parent, drop)
    assert made == cached, (made, cached)
    stamp.write_text(spec)
    return made


def collect_wheels(platforms, offline=False):
    """Copy every platform's wheels (as `platform_wheel` makes them: linux-x64's onnxruntime
    trimmed) into ./wheels (one copy per file name) and remove any other wheel there. Returns the
    sorted names."""
    names = {}
    for platform in platforms:
        for whl in [platform_wheel(platform, w) for w in fetch_wheels(platform, offline)]:
            target = WHEELS / whl.name
            if not target.exists() or target.stat().st_size != whl.stat().st_size:
                shutil.copyfile(whl, target)
            names[whl.name] = target
    for stale in WHEELS.glob("*.whl"):
        if stale.name not in names:
            stale.unlink()
            print(f"[build] removed {stale.relative_to(ROOT)} (no longer bundled)", flush=True)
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
    required = REQUIRED + [r for r in REQUIRED_IF_PRESENT if (ROOT / r).exists()]
    problems = [f"missing {r}" for r in required if r not in names]
    models = [n for n in names if re.fullmatch(r"models/[^/]+\.onnx", n)]
    if not models:
        problems.append("no models/*.onnx")
    problems += [f"{m} ships without its card {m[:-5]}.json" for m in models if m[:-5] + ".json" not in names]
    problems += [f"should not ship {n}" for n in names if any(p.search(n) for p in FORBIDDEN)]
    problems += [f"unexpectedly large file {n}" for n in large]
    if f'platforms = ["{platform}"]' not in manifest:
        problems.append(f"manifest is not marked for {platform}")
    wheels = [n for n in names if n.endswith(".whl")]
    dists = sorted(wheel_dist_version(Path(w).name)[0] for w in wheels)
    if dists != sorted(RUNTIME_DISTS) or any(not w.startswith("wheels/") for w in wheels):
        problems.append(f"expected exactly one wheel each of {sorted(RUNTIME_DISTS)} in wheels/, found {wheels}")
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
