"""BVH reader: any hierarchy, any channel order, 3- or 6-channel joints (or any subset of the six).

Position channels replace the joint's OFFSET (Blender's importer does the same); rotation channels
compose intrinsically in the order they are listed (ZXY -> Rz @ Rx @ Ry), in degrees.
"""
from pathlib import Path

import numpy as np

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.rotations import euler_to_matrix
from .source import SourceMotion

_CHANNELS = {"xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation"}


def _tokens(lines):
    for lineno, line in enumerate(lines, 1):
        for tok in line.replace("{", " { ").replace("}", " } ").split():
            yield lineno, tok


def read_bvh(path):
    path = Path(path)
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path) from None
    lines = text.splitlines()
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip().upper().startswith("MOTION")), None)
    if motion_line is None:
        raise InputError("no MOTION section (not a BVH file?)", path=path)
    toks = list(_tokens(lines[:motion_line]))
    names, parents, offsets, chans = [], [], [], []  # chans: list of (joint, [channel names])
    stack, pos = [], 0

    def take(expect=None):
        nonlocal pos
        if pos >= len(toks):
            raise InputError("unexpected end of HIERARCHY", path=path, line=motion_line + 1)
        ln, tok = toks[pos]
        pos += 1
        if expect is not None and tok.upper() != expect:
            raise InputError(f"expected {expect!r}, found {tok!r}", path=path, line=ln)
        return ln, tok

    def number(ln, tok):
        try:
            v = float(tok)
        except ValueError:
            raise InputError(f"expected a number, found {tok!r}", path=path, line=ln) from None
        if not np.isfinite(v):
            raise InputError(f"non-finite number {tok!r}", path=path, line=ln)
        return v

    ln, tok = take()
    if tok.upper() != "HIERARCHY":
        raise InputError(f"file must start with HIERARCHY, found {tok!r}", path=path, line=ln)
    while pos < len(toks):
        ln, tok = take()
        key = tok.upper()
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and (names or stack):
                raise InputError("more than one ROOT is not supported", path=path, line=ln)
            if key == "JOINT" and not stack:
                raise InputError("JOINT outside any ROOT", path=path, line=ln)
            _, name = take()
            if name in names:
                raise InputError(f"duplicate joint name {name!r}", path=path, line=ln)
            parent = stack[-1] if stack else -1
            take("{")
            j = len(names)
            names.append(name)
            parents.append(parent)
            offsets.append(None)
            stack.append(j)
        elif key == "END":
            ln2, site = take()
            if site.upper() != "SITE":
                raise InputError(f"expected 'End Site', found {site!r}", path=path, line=ln2)
            if not stack:
                raise InputError("End Site outside any joint", path=path, line=ln)
            take("{")
            parent = stack[-1]
            base = f"{names[parent]}_end"
            name, k = base, 1
            while name in names:
                k += 1
                name = f"{base}{k}"
            j = len(names)
            names.append(name)
            parents.append(parent)
            offsets.append(None)
            stack.append(j)
        elif key == "OFFSET":
            if not stack:
                raise InputError("OFFSET outside any joint", path=path, line=ln)
            offsets[stack[-1]] = [number(*take()) for _ in range(3)]
        elif key == "CHANNELS":
            if not stack:
                raise InputError("CHANNELS outside any joint", path=path, line=ln)
            ln2, n = take()
            n = int(number(ln2, n))
            if n < 0 or n > 6:
                raise InputError(f"a joint can have 0-6 channels, not {n}", path=path, line=ln2)
            cs = []
            for _ in range(n):
                ln3, c = take()
                if c.lower() not in _CHANNELS:
                    raise InputError(f"unknown channel {c!r}", path=path, line=ln3)
                cs.append(c.lower())
            chans.append((stack[-1], cs))
        elif key == "}":
            if not stack:
                raise InputError("unbalanced '}'", path=path, line=ln)
            j = stack.pop()
            if offsets[j] is None:
                raise InputError(f"joint {names[j]!r} has no OFFSET", path=path, line=ln)
        else:
            raise InputError(f"unexpected {tok!r} in HIERARCHY", path=path, line=ln)
    if stack:
        raise InputError("HIERARCHY ends inside a joint (missing '}')", path=path, line=motion_line)
    if not names:
        raise InputError("HIERARCHY has no ROOT", path=path, line=motion_line)

    # MOTION header
    n_frames, frame_time, i = None, None, motion_line + 1
    while i < len(lines) and (n_frames is None or frame_time is None):
        s = lines[i].strip()
        i += 1
        if not s:
            continue
        head, _, val = s.partition(":")
        if head.strip().lower() == "frames":
            try:
                n_frames = int(val)
            except ValueError:
                raise InputError(f"bad frame count {val.strip()!r}", path=path, line=i) from None
        elif head.strip().lower() == "frame time":
            try:
                frame_time = float(val)
            except ValueError:
                raise InputError(f"bad Frame Time {val.strip()!r}", path=path, line=i) from None
        else:
            raise InputError(f"expected 'Frames:' and 'Frame Time:', found {s[:40]!r}", path=path, line=i)
    if n_frames is None or frame_time is None:
        raise InputError("MOTION section lacks 'Frames:' or 'Frame Time:'", path=path, line=i)
    if not (frame_time > 0 and np.isfinite(frame_time)):
        raise InputError(f"Frame Time must be positive, not {frame_time}", path=path, line=i)
    if n_frames < 1:
        raise InputError("the clip has no frames", path=path, line=i)

    n_ch = sum(len(c) for _, c in chans)
    data_lines = [(k, ln) for k, ln in enumerate(lines[i:], i + 1) if ln.strip()]
    if len(data_lines) < n_frames:
        raise InputError(f"header says {n_frames} frames but the file holds {len(data_lines)} "
                         "(truncated?)", path=path, frame=len(data_lines))
    data_lines = data_lines[:n_frames]
    try:
        values = np.array(" ".join(ln for _, ln in data_lines).split(), dtype=np.float64)
        ok = values.size == n_frames * n_ch and np.isfinite(values).all()
    except ValueError:
        ok = False
    if not ok:
        for f, (lineno, ln) in enumerate(data_lines):
            parts = ln.split()
            if len(parts) != n_ch:
                raise InputError(f"expected {n_ch} values, found {len(parts)}", path=path,
                                 line=lineno, frame=f)
            try:
                row = np.array(parts, dtype=np.float64)
            except ValueError:
                raise InputError("non-numeric value", path=path, line=lineno, frame=f) from None
            if not np.isfinite(row).all():
                raise InputError("non-finite value", path=path, line=lineno, frame=f)
    values = values.reshape(n_frames, n_ch)

    J = len(names)
    offsets = np.array(offsets, dtype=np.float64)
    local = np.broadcast_to(np.eye(3), (n_frames, J, 3, 3)).copy()
    root_pos = np.broadcast_to(offsets[0], (n_frames, 3)).copy()
    overrides = {}
    col = 0
    for j, cs in chans:
        block = values[:, col:col + len(cs)]
        col += len(cs)
        rot = [(k, c[0].upper()) for k, c in enumerate(cs) if c.endswith("rotation")]
        if rot:
            order = "".join(a for _, a in rot)
            local[:, j] = euler_to_matrix(np.deg2rad(block[:, [k for k, _ in rot]]), order)
        loc = {c[0]: k for k, c in enumerate(cs) if c.endswith("position")}
        if loc:
            p = np.broadcast_to(offsets[j], (n_frames, 3)).copy()
            for axis, k in loc.items():
                p[:, "xyz".index(axis)] = block[:, k]
            if j == 0:
                root_pos = p
            else:
                overrides[j] = p
    return SourceMotion(path=str(path), names=names, parents=np.array(parents), offsets=offsets,
                        local_rots=local, root_pos=root_pos, fps=1.0 / frame_time,
                        joint_pos_override=overrides, fmt="bvh")
