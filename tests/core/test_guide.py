"""docs/guide.md matches the code: its pictures are exactly those scripts/render_guide_images.py
renders (and are committed, small PNGs of the script's size), the UI labels it names in bold exist
in the extension's code, and its command lines parse with the commands' own argument parsers."""
import argparse
import importlib
import importlib.util
import re
import shlex
import struct
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "guide.md"
# Blender's own menu and button names the guide walks through (not in this code base).
BLENDER_UI = {"edit", "preferences", "get extensions", "install from disk…", "add-ons", "file", "import"}


def render_script():
    spec = importlib.util.spec_from_file_location("render_guide_images", ROOT / "scripts" / "render_guide_images.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # numpy only at import time; bpy is imported in main()
    return mod


def guide_text():
    return GUIDE.read_text(encoding="utf-8")


def png_size(path):
    data = path.read_bytes()[:24]
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def test_guide_pictures_are_the_rendered_ones():
    script = render_script()
    referenced = re.findall(r"!\[[^\]]*\]\(images/([\w\-]+)\.png\)", guide_text())
    assert referenced, "the guide has no pictures"
    assert sorted(referenced) == sorted(script.IMAGES), "guide pictures != the render script's IMAGES"
    assert set(script.RENDER) == set(script.IMAGES)
    for name in referenced:
        path = ROOT / "docs" / "images" / f"{name}.png"
        assert path.is_file(), f"{path} missing: run python scripts/render_guide_images.py"
        assert png_size(path) == script.SIZE, f"{path} was not rendered at the script's size"
        assert path.stat().st_size < 150 * 1024, f"{path} is over 150 KB"


def ui_strings():
    """Labels the extension shows: bl_label, bl_category, name=/text= strings, enum item names."""
    found = set()
    for path in list((ROOT / "operators").glob("*.py")) + list((ROOT / "ui").glob("*.py")):
        src = path.read_text(encoding="utf-8")
        found |= set(re.findall(r"bl_(?:label|category)\s*=\s*\"([^\"]+)\"", src))
        found |= set(re.findall(r"\b(?:name|text)=\"([^\"]+)\"", src))
        found |= set(re.findall(r"\('\w+', \"([^\"]+)\"", src))  # enum items
    manifest = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    found |= set(re.findall(r"^name\s*=\s*\"([^\"]+)\"", manifest, re.M))
    return {s.lower() for s in found}


def test_bold_labels_in_the_guide_exist_in_the_ui():
    known = ui_strings() | BLENDER_UI
    missing = []
    for bold in re.findall(r"\*\*([^*]+)\*\*", guide_text()):
        for part in bold.split(" → "):
            if part.strip().lower() not in known:
                missing.append(part)
    assert not missing, f"labels the guide names but the UI does not have: {missing}"


def command_lines():
    """Each `python -m gaip_blender ...` line of the guide's code blocks, continuation lines joined."""
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", guide_text(), re.S):
        for cmd in block.replace("\\\n", " ").splitlines():
            if cmd.strip().startswith("python -m gaip_blender"):
                lines.append(shlex.split(cmd)[3:])
    return lines


def parser_for(command):
    from gaip_mocap.devtools.cli import COMMANDS
    module, _ = COMMANDS[command]
    mod = importlib.import_module(f"devtools.commands.{module}")
    p = argparse.ArgumentParser(prog=command, exit_on_error=False)
    mod.add_arguments(p)
    return p


def test_guide_command_lines_parse():
    lines = command_lines()
    assert {a[0] for a in lines} >= {"simulate", "bake"}
    for argv in lines:
        parser_for(argv[0]).parse_args(argv[1:])  # raises on an unknown or malformed option


def test_every_option_the_guide_names_exists():
    text = guide_text()
    options = set()
    for command in ("simulate", "bake", "evaluate"):
        options |= {o for a in parser_for(command)._actions for o in a.option_strings}
    named = set(re.findall(r"(?<![\w-])--[a-z][a-z\-]+", text))
    assert named and named <= options, f"options not found in any command: {named - options}"


def test_render_script_rejects_an_unknown_image():
    script = render_script()
    with pytest.raises(SystemExit):
        script.main(["--only", "no-such-image"])
