"""The interface of benchmarks/dec_check.py: last stdout line is one JSON object with fixed keys."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import trimesh

from solvers.dec import bcc_tets

ROOT = Path(__file__).resolve().parents[2]
KEYS = ["V", "E", "F", "T", "euler", "betti", "max_abs_dd", "min_dual_volume", "nonpositive_duals",
        "harmonic_dim", "build_seconds"]


def run(*args):
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "dec_check.py"), *args],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_dec_check_surface(tmp_path):
    s = trimesh.creation.icosphere(2)
    path = tmp_path / "sphere.obj"
    s.export(path)
    r = run(str(path))
    assert list(r) == KEYS
    assert (r["V"], r["E"], r["F"], r["T"]) == (162, 480, 320, 0)
    assert r["euler"] == 2 and r["betti"] == [1, 0, 1] and r["harmonic_dim"] == 0
    assert r["max_abs_dd"] == 0 and r["nonpositive_duals"] == 0 and r["min_dual_volume"] > 0


def test_dec_check_tets(tmp_path):
    mask = np.ones((5, 5, 2), dtype=bool)
    mask[2, 2, :] = False
    V, T = bcc_tets((5, 5, 2), mask=mask)
    np.save(tmp_path / "n.npy", V)
    np.save(tmp_path / "t.npy", T)
    r = run("--tets", str(tmp_path / "n.npy"), str(tmp_path / "t.npy"))
    assert list(r) == KEYS
    assert r["T"] == len(T) and r["betti"] == [1, 1, 0, 0] and r["euler"] == 0
    assert r["harmonic_dim"] == 1 and r["max_abs_dd"] == 0 and r["nonpositive_duals"] == 0
