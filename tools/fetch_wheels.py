"""Download the wheels the extension bundles, for every platform and Python it supports.

    python tools/fetch_wheels.py            # fill ./wheels, check the manifest lists exactly them
    python tools/fetch_wheels.py --write-manifest   # rewrite the manifest's wheels = [...] block

Pins come from tools/extension_wheels.txt. Downloads are cached outside the
repository in ``$DDG_CACHE`` (default ``~/.cache/ddg_physics``) under a folder
keyed by the hash of the pin file, so a second run (and CI on a clean clone)
downloads nothing. numpy is never bundled: Blender ships its own.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PINS = ROOT / "tools" / "extension_wheels.txt"
MANIFEST = ROOT / "blender_manifest.toml"
WHEELS = ROOT / "wheels"

# Blender platform -> pip --platform tag (the oldest OS each Blender 4.5+ build runs on).
PLATFORMS = {
    "linux-x64": "manylinux_2_28_x86_64",
    "windows-x64": "win_amd64",
    "macos-arm64": "macosx_12_0_arm64",
    "macos-x64": "macosx_11_0_x86_64",
}
# Blender 4.5–5.0 run Python 3.11, 5.1+ Python 3.13.
PYTHONS = ["3.11", "3.13"]


def cache_dir() -> Path:
    base = Path(os.environ.get("DDG_CACHE", Path.home() / ".cache" / "ddg_physics"))
    key = hashlib.sha256(PINS.read_bytes()).hexdigest()[:12]
    return base / f"extension-wheels-{key}"


def pins(platform: str | None = None, python: str | None = None, with_tags: bool = False) -> list:
    """The requirement pins, those of ``platform`` and ``python`` only if given: a pin line may end in
    conditions ``; platforms = linux-x64 windows-x64`` and ``; pythons = 3.11`` (a package with wheels for
    some platforms or Pythons only), and ``; macos = 15.0``: its macOS wheels are fetched for that macOS
    (newer than the one Blender needs: a wheel that does not load there leaves the add-on its fallback).
    ``with_tags``: ``(pin, pip platform tag)`` pairs instead (``platform`` must be given)."""
    out = []
    for ln in PINS.read_text().splitlines():
        ln = ln.split("#")[0].strip()
        if not ln:
            continue
        req, *conds = [part.strip() for part in ln.split(";")]
        keep, tag = True, PLATFORMS.get(platform)
        for cond in conds:
            key, _, value = cond.partition("=")
            key, values = key.strip(), value.split()
            if key == "macos" and len(values) == 1 and re.fullmatch(r"\d+\.\d+", values[0]):
                if platform is not None and platform.startswith("macos"):
                    tag = re.sub(r"macosx_\d+_\d+", "macosx_" + values[0].replace(".", "_"), tag)
                continue
            allowed = {"platforms": set(PLATFORMS), "pythons": set(PYTHONS)}.get(key)
            if allowed is None or not values or not set(values) <= allowed:
                raise SystemExit(f"fetch_wheels: cannot read the pin condition {cond!r}")
            given = platform if key == "platforms" else python
            if given is not None and given not in values:
                keep = False
        if keep:
            out.append((req, tag) if with_tags else req)
    return out


def download(dest: Path) -> None:
    stamp = dest / ".complete"
    if stamp.exists():
        return
    dest.mkdir(parents=True, exist_ok=True)
    for plat in PLATFORMS:
        for py in PYTHONS:
            by_tag: dict[str, list[str]] = {}
            for req, tag in pins(plat, py, with_tags=True):
                by_tag.setdefault(tag, []).append(req)
            for tag, reqs in by_tag.items():
                cmd = [
                    sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
                    "--only-binary=:all:", "--no-deps", "--platform", tag, "--python-version", py,
                    "--implementation", "cp", "-d", str(dest), *reqs,
                ]
                print(f"fetch_wheels: {plat} cp{py.replace('.', '')} ({tag})", flush=True)
                subprocess.run(cmd, check=True)
    stamp.write_text("ok\n")


def manifest_wheels() -> list[str]:
    text = MANIFEST.read_text()
    block = re.search(r"^wheels\s*=\s*\[(.*?)\]", text, re.S | re.M)
    return re.findall(r'"\./wheels/([^"]+)"', block.group(1)) if block else []


def write_manifest(names: list[str]) -> None:
    text = MANIFEST.read_text()
    body = "".join(f'  "./wheels/{n}",\n' for n in names)
    new = re.sub(r"^wheels\s*=\s*\[.*?\]", "wheels = [\n" + body + "]", text, count=1, flags=re.S | re.M)
    MANIFEST.write_text(new)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write-manifest", action="store_true", help="rewrite the manifest's wheel list")
    args = ap.parse_args()
    src = cache_dir()
    download(src)
    names = sorted(p.name for p in src.glob("*.whl"))
    if any(n.startswith("numpy-") for n in names):
        print("fetch_wheels: numpy must never be bundled", file=sys.stderr)
        return 1
    if WHEELS.exists():
        shutil.rmtree(WHEELS)
    WHEELS.mkdir()
    for n in names:
        try:
            os.link(src / n, WHEELS / n)
        except OSError:
            shutil.copy2(src / n, WHEELS / n)
    if args.write_manifest:
        write_manifest(names)
    listed = manifest_wheels()
    if sorted(listed) != names:
        print("fetch_wheels: blender_manifest.toml wheels differ from the pinned downloads;"
              " run `python tools/fetch_wheels.py --write-manifest`", file=sys.stderr)
        print("  manifest:  " + ", ".join(sorted(listed)), file=sys.stderr)
        print("  downloads: " + ", ".join(names), file=sys.stderr)
        return 1
    print(f"fetch_wheels: {len(names)} wheels in {WHEELS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
