#!/usr/bin/env bash
# bpy (Blender as a Python module) links system X11/GL libraries. Check for them on Linux and, when
# we are root with apt-get, install what is missing instead of failing later with an obscure
# "cannot open shared object file" from `import bpy`.
set -euo pipefail
[ "$(uname -s)" = "Linux" ] || exit 0
# soname -> Debian/Ubuntu package
declare -A PKG=(
  [libX11.so.6]=libx11-6 [libXrender.so.1]=libxrender1 [libXfixes.so.3]=libxfixes3
  [libXi.so.6]=libxi6 [libxkbcommon.so.0]=libxkbcommon0 [libSM.so.6]=libsm6
  [libGL.so.1]=libgl1 [libEGL.so.1]=libegl1
)
missing=()
for so in "${!PKG[@]}"; do
  ldconfig -p 2>/dev/null | grep -q "$so" || missing+=("${PKG[$so]}")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "bpy needs these system libraries: ${missing[*]}" >&2
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"
else
  echo "install them with your package manager (e.g. sudo apt-get install ${missing[*]})" >&2
  exit 1
fi
