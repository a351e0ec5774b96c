"""PC2 point-cache files (the format of Blender's Mesh Cache modifier), numpy only.

Layout (little endian): ``char[12] "POINTCACHE2\\0"``, ``int32 version = 1``,
``int32 n_points``, ``float32 start_frame``, ``float32 sample_rate``,
``int32 n_samples``, then ``n_samples × n_points × 3`` float32 positions.
Positions are in the object's local space (what the modifier replaces).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["PC2Writer", "read_pc2"]

_MAGIC = b"POINTCACHE2\0"
_HEADER = np.dtype([("magic", "S12"), ("version", "<i4"), ("points", "<i4"), ("start", "<f4"), ("rate", "<f4"), ("samples", "<i4")])


class PC2Writer:
    """Stream frames into a PC2 file; the header's sample count is patched on close.

    Writes to ``path + ".tmp"`` and renames on :meth:`close`, so a crash never
    leaves a half-written cache where a valid one was. Use as a context manager.
    """

    def __init__(self, path, n_points: int, start_frame: float, sample_rate: float = 1.0):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.n_points = int(n_points)
        self.start_frame = float(start_frame)
        self.sample_rate = float(sample_rate)
        self.samples = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.tmp, "wb")
        self._write_header()

    def _write_header(self):
        h = np.zeros((), _HEADER)
        h["magic"], h["version"], h["points"] = _MAGIC, 1, self.n_points
        h["start"], h["rate"], h["samples"] = self.start_frame, self.sample_rate, self.samples
        self._fh.seek(0)
        self._fh.write(h.tobytes())
        self._fh.seek(0, os.SEEK_END)

    def write(self, positions: np.ndarray) -> None:
        """Append one frame, ``(n_points, 3)`` float positions."""
        p = np.ascontiguousarray(positions, dtype="<f4").reshape(-1, 3)
        if len(p) != self.n_points:
            raise ValueError(f"frame has {len(p)} points, cache has {self.n_points}")
        self._fh.write(p.tobytes())
        self.samples += 1

    def close(self) -> Path:
        if self._fh is None:
            return self.path
        self._write_header()
        self._fh.close()
        self._fh = None
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self.tmp.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()


def read_pc2(path):
    """Read a PC2 file: returns ``(positions (samples, points, 3) float32, start_frame, sample_rate)``."""
    raw = Path(path).read_bytes()
    h = np.frombuffer(raw[: _HEADER.itemsize], _HEADER)[0]
    if h["magic"] != _MAGIC.rstrip(b"\0") and h["magic"] != _MAGIC:
        raise ValueError(f"{path} is not a PC2 file")
    data = np.frombuffer(raw[_HEADER.itemsize :], "<f4")
    n, s = int(h["points"]), int(h["samples"])
    return data[: n * s * 3].reshape(s, n, 3), float(h["start"]), float(h["rate"])
