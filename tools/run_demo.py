"""Run every sample scene headless: ``make demo``.

Each ``sample_scenes/*.py`` runs in its own process (Blender as a module)
against the built extension installed into an isolated user directory
(``build/blender_user_demo``), and writes ``out/<scene>.blend`` and
``out/<scene>.png``. Exits non-zero if any scene fails or writes nothing.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out"
USER = ROOT / "build" / "blender_user_demo"


def main() -> int:
    OUT.mkdir(exist_ok=True)
    sys.path.insert(0, str(ROOT / "tools"))
    import blender_session

    zip_path = blender_session.platform_zip()
    shutil.rmtree(USER, ignore_errors=True)  # install the freshly built zip, never a stale copy
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(USER), DDG_EXTENSION_ZIP=str(zip_path))
    failures = 0
    for script in sorted((ROOT / "sample_scenes").glob("*.py")):
        if script.name.startswith("_"):
            continue
        t0 = time.perf_counter()
        print(f"demo: {script.name}", flush=True)
        res = subprocess.run([sys.executable, str(script), "--out", str(OUT)], env=env, cwd=ROOT)
        stem = script.stem
        made = [p for p in (OUT / f"{stem}.blend", OUT / f"{stem}.png") if p.exists()]
        ok = res.returncode == 0 and len(made) == 2
        failures += not ok
        print(f"demo: {script.name} {'ok' if ok else 'FAILED'} in {time.perf_counter() - t0:.1f} s "
              f"-> {', '.join(str(p.relative_to(ROOT)) for p in made)}", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
