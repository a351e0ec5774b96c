#!/usr/bin/env bash
# Create (or reuse) a virtual environment from a pinned requirements file.
#   tools/bootstrap_venv.sh PYTHON VENV_DIR REQUIREMENTS
# Wheels are downloaded once into $DDG_CACHE/pip-wheels/<name>-<hash of requirements>/
# (outside the repository, so clean clones and CI reuse them) and installed offline.
set -euo pipefail
py="$1"; venv="$2"; req="$3"
cache="${DDG_CACHE:-$HOME/.cache/ddg_physics}"
hash=$(sha256sum "$req" | cut -c1-12)
stamp="$venv/.ddg-stamp"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$hash" ] && [ -x "$venv/bin/python" ]; then
  exit 0
fi
if ! command -v "$py" >/dev/null 2>&1 && [ ! -x "$py" ]; then
  echo "bootstrap: $py not found (Python $(basename "$req") needs it; see README › Requirements)" >&2
  exit 1
fi
wheels="$cache/pip-wheels/$(basename "$req" .txt)-$hash"
if [ ! -f "$wheels/.complete" ]; then
  echo "bootstrap: downloading wheels for $req into $wheels"
  mkdir -p "$wheels"
  "$py" -m pip download --disable-pip-version-check --quiet --only-binary=:all: -r "$req" -d "$wheels"
  touch "$wheels/.complete"
fi
echo "bootstrap: creating $venv"
rm -rf "$venv"
"$py" -m venv "$venv"
"$venv/bin/python" -m pip install --disable-pip-version-check --quiet --no-index --find-links "$wheels" -r "$req"
echo "$hash" > "$stamp"
