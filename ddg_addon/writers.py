"""numpy → Blender: write solver results back with ``foreach_set``.

Ownership rules (the user's data is never lost):

* shape keys the add-on creates are named ``ddg_<solver>_<frame:04d>``; a
  re-bake removes only keys with its own prefix (and their animation), never
  the user's keys;
* PC2 caches live in a ``ddg_cache`` folder next to the saved .blend (the
  extension's user folder for an unsaved file) and are read by a Mesh Cache
  modifier named ``DDG Cache <solver>``;
* UV maps: the add-on writes into ``DDG_*`` layers it may replace; writing into
  any other existing layer needs ``replace=True`` (the user picked it);
* attributes named ``ddg_*`` are the add-on's and are replaced on re-run.
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy
import numpy as np

__all__ = [
    "OUTPUT_ITEMS",
    "choose_output",
    "ShapeKeyWriter",
    "PC2CacheWriter",
    "remove_shape_keys",
    "write_uv",
    "write_point_attribute",
    "write_color_attribute",
    "write_curve_object",
    "CurveShapeKeyWriter",
    "cache_directory",
    "frame_time",
    "write_shape_key",
]

OUTPUT_ITEMS = [
    ("AUTO", "Auto", "PC2 cache above 100 frames or 5 million vertex-frames, shape keys otherwise"),
    ("SHAPE_KEYS", "Shape Keys", "One shape key per frame, keyframed so frame f shows key f (saved in the .blend)"),
    ("PC2", "PC2 Cache", "A point-cache file next to the .blend, played by a Mesh Cache modifier (long bakes)"),
]


def choose_output(mode: str, n_frames: int, n_vertices: int) -> str:
    """Resolve ``'AUTO'`` to ``'PC2'`` above 100 frames or 5e6 vertex-frames, else ``'SHAPE_KEYS'``."""
    if mode != "AUTO":
        return mode
    return "PC2" if (n_frames > 100 or n_frames * n_vertices > 5_000_000) else "SHAPE_KEYS"


def frame_time(scene, frame: int) -> float:
    """Time in seconds of ``frame``: ``(frame − frame_start) · fps_base / fps``."""
    return (frame - scene.frame_start) * scene.render.fps_base / scene.render.fps


# --- shape keys --------------------------------------------------------------------------


def _key_fcurves(key):
    """The F-curve collection animating a shape-key datablock, or None (slotted actions in 4.4+)."""
    ad = key.animation_data
    if ad is None or ad.action is None:
        return None
    action = ad.action
    try:
        from bpy_extras import anim_utils

        slot = getattr(ad, "action_slot", None)
        if slot is not None and hasattr(anim_utils, "action_get_channelbag_for_slot"):
            bag = anim_utils.action_get_channelbag_for_slot(action, slot)
            return None if bag is None else bag.fcurves
    except ImportError:
        pass
    return getattr(action, "fcurves", None)  # Blender < 4.4 only; removed in 5.0


def remove_shape_keys(obj, prefix: str, drop_lone_basis: bool = False) -> int:
    """Delete the shape keys named ``prefix…`` (and their F-curves); returns how many.

    With ``drop_lone_basis`` a ``Basis`` left with no other key is removed as
    well (it was created by the bake), so the mesh is as before the bake.
    """
    key = obj.data.shape_keys
    if key is None:
        return 0
    names = [kb.name for kb in key.key_blocks if kb.name.startswith(prefix)]
    fcurves = _key_fcurves(key)
    if fcurves is not None:
        for fc in [fc for fc in fcurves if any(f'key_blocks["{n}"]' in fc.data_path for n in names)]:
            fcurves.remove(fc)
    for n in names:
        obj.shape_key_remove(key.key_blocks[n])
    key = obj.data.shape_keys
    if drop_lone_basis and names and key is not None and len(key.key_blocks) == 1 and key.key_blocks[0].name == "Basis":
        obj.shape_key_remove(key.key_blocks[0])
    return len(names)


class ShapeKeyWriter:
    """Write one shape key per baked frame, keyframed 0 → 1 → 0 so frame f shows key f.

    ``prefix`` is the add-on-owned name prefix (``"ddg_shell_"``); keys are
    named by absolute frame (``ddg_shell_0001``). When the first frame is
    written, the previous bake is removed — keys with this prefix, plus
    whatever ``cleanup()`` removes (e.g. a cache modifier) — and the user's keys
    are kept; so a bake cancelled before its first frame leaves the old one
    intact. A ``Basis`` key is created from the current mesh if the mesh has
    none. Positions are local (object space), ``(n, 3)``.
    """

    def __init__(self, obj, prefix: str, cleanup=None):
        if obj.type not in {"MESH", "CURVE"}:
            raise ValueError("shape keys need a mesh or curve object")
        self.obj = obj
        self.prefix = prefix
        self.frames: list[int] = []
        self._cleanup = cleanup
        self.key = None

    def _prepare(self):
        if self._cleanup is not None:
            self._cleanup()
        remove_shape_keys(self.obj, self.prefix)
        if self.obj.data.shape_keys is None:
            self.obj.shape_key_add(name="Basis", from_mix=False)
        self.key = self.obj.data.shape_keys
        self.key.use_relative = True

    def _points(self, kb):
        return kb.data

    def write(self, frame: int, positions: np.ndarray) -> None:
        if self.key is None:
            self._prepare()
        kb = self.obj.shape_key_add(name=f"{self.prefix}{frame:04d}", from_mix=False)
        flat = np.ascontiguousarray(positions, dtype=np.float32).ravel()
        data = self._points(kb)
        if len(flat) != 3 * len(data):
            raise ValueError(f"frame {frame}: {len(flat) // 3} positions for {len(data)} points")
        data.foreach_set("co", flat)
        kb.value = 0.0
        self.frames.append(int(frame))

    def finish(self) -> list[int]:
        """Keyframe the written keys; returns the frames written."""
        frames = sorted(self.frames)
        if not frames or self.key is None:
            return frames
        for f in frames:
            kb = self.key.key_blocks[f"{self.prefix}{f:04d}"]
            kb.value = 0.0
            kb.keyframe_insert("value", frame=f)  # creates action / slot / F-curve on every version
        fcurves = _key_fcurves(self.key)
        first, last = frames[0], frames[-1]
        for f in frames:
            path = f'key_blocks["{self.prefix}{f:04d}"].value'
            fc = fcurves.find(path) if fcurves is not None else None
            if fc is None:
                continue
            # 0 → 1 → 0; the first and last keys hold 1 outside the baked range.
            pts = ([(f - 1, 0.0)] if f > first else []) + [(f, 1.0)] + ([(f + 1, 0.0)] if f < last else [])
            fc.keyframe_points.clear()
            fc.keyframe_points.add(len(pts))
            fc.keyframe_points.foreach_set("co", np.array(pts, np.float32).ravel())
            interp = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
            fc.keyframe_points.foreach_set("interpolation", np.full(len(pts), interp, np.int32))
            fc.extrapolation = "CONSTANT"
            fc.update()
        return frames


class CurveShapeKeyWriter(ShapeKeyWriter):
    """Shape keys on a curve object (POLY splines): ``co`` per point, optional ``tilt``."""

    def write(self, frame: int, positions: np.ndarray, tilt: np.ndarray | None = None) -> None:
        super().write(frame, positions)
        if tilt is not None:
            kb = self.key.key_blocks[f"{self.prefix}{frame:04d}"]
            kb.data.foreach_set("tilt", np.ascontiguousarray(tilt, np.float32).ravel())


# --- PC2 cache + Mesh Cache modifier -----------------------------------------------------


def cache_directory(package: str | None) -> tuple[Path, str | None]:
    """Folder for caches: ``//ddg_cache`` next to the saved .blend, else the extension's user folder.

    Returns ``(path, warning)``; ``warning`` is set when the file is unsaved
    (the cache then lives in the user folder and is not moved with the file).
    """
    if bpy.data.filepath:
        return Path(bpy.path.abspath("//ddg_cache")), None
    base = None
    if package:
        try:
            base = Path(bpy.utils.extension_path_user(package, path="cache", create=True))
        except (ValueError, TypeError, AttributeError):
            base = None
    if base is None:
        base = Path(bpy.utils.user_resource("SCRIPTS")) / "ddg_cache"
    return base, "the .blend is not saved: the cache is in the extension's user folder; save the file and re-bake to keep it next to the .blend"


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


class PC2CacheWriter:
    """Stream frames into ``<cache>/<object>_<solver>.pc2`` and attach a Mesh Cache modifier.

    The modifier (``DDG Cache <solver>``) is placed first in the stack, so it
    replaces the rest positions the solver started from; frame ``frame_start``
    of the file is the scene frame it was baked at.
    """

    def __init__(self, obj, solver: str, n_points: int, start_frame: int, package: str | None = None,
                 cleanup=None):
        from ..solvers.pc2 import PC2Writer

        self._cleanup = cleanup
        self.obj = obj
        self.solver = solver
        folder, self.warning = cache_directory(package)
        self.path = folder / f"{_safe(obj.name)}_{_safe(solver)}.pc2"
        self._writer = PC2Writer(self.path, n_points, start_frame, 1.0)
        self.start_frame = start_frame
        self.frames: list[int] = []

    def write(self, frame: int, positions: np.ndarray) -> None:
        if not self.frames and self._cleanup is not None:
            self._cleanup()  # remove the previous bake only once there is a new frame
        self._writer.write(positions)
        self.frames.append(int(frame))

    def finish(self) -> list[int]:
        if not self.frames:
            self._writer.abort()
            return []
        self._writer.close()
        name = f"DDG Cache {self.solver}"
        mod = self.obj.modifiers.get(name)
        if mod is None:
            mod = self.obj.modifiers.new(name=name, type="MESH_CACHE")
        mod.cache_format = "PC2"
        path = str(self.path)
        if bpy.data.filepath:
            try:
                path = bpy.path.relpath(path)
            except ValueError:
                pass
        mod.filepath = path
        mod.time_mode = "FRAME"
        mod.play_mode = "SCENE"
        mod.frame_start = float(self.start_frame)
        mod.frame_scale = 1.0
        mod.deform_mode = "OVERWRITE"
        mod.interpolation = "LINEAR"
        mod.forward_axis = "POS_Y"
        mod.up_axis = "POS_Z"
        idx = list(self.obj.modifiers).index(mod)
        if idx != 0:
            self.obj.modifiers.move(idx, 0)
        return list(self.frames)

    def abort(self) -> None:
        self._writer.abort()


# --- UV maps -----------------------------------------------------------------------------


def write_uv(mesh, uv: np.ndarray, name: str = "DDG_Conformal", *, loop_mask: np.ndarray | None = None,
             replace: bool = False, make_active: bool = True):
    """Write per-loop UVs ``(l, 2)`` into layer ``name``.

    A missing layer is created. An existing ``DDG_*`` layer is the add-on's and
    is updated; any other existing layer is only written with ``replace=True``
    (raises ``PermissionError`` otherwise). With ``loop_mask`` ``(l,)`` only
    those loops change (Edit-Mode unwraps of a selection). Object Mode only:
    in Edit Mode the UVs live in the edit BMesh, so callers switch to Object
    Mode for the write and back (as the UV operator does).
    """
    layer = mesh.uv_layers.get(name)
    if layer is not None and not name.startswith("DDG_") and not replace:
        raise PermissionError(f"UV map {name!r} exists and is not the add-on's; choose it explicitly to overwrite")
    if layer is None:
        if len(mesh.uv_layers) >= 8:
            raise RuntimeError("the mesh already has 8 UV maps (Blender's limit)")
        layer = mesh.uv_layers.new(name=name, do_init=False)
    l = len(mesh.loops)
    uv = np.asarray(uv, np.float32).reshape(l, 2)
    if loop_mask is not None:
        old = np.empty(2 * l, np.float32)
        layer.uv.foreach_get("vector", old)
        old = old.reshape(l, 2)
        old[np.asarray(loop_mask, bool)] = uv[np.asarray(loop_mask, bool)]
        uv = old
    layer.uv.foreach_set("vector", uv.ravel())
    if make_active:
        mesh.uv_layers.active = layer
    mesh.update()
    return layer


# --- attributes --------------------------------------------------------------------------


def _fresh_attribute(attributes, name, data_type, domain):
    old = attributes.get(name)
    if old is not None:
        if not name.startswith("ddg_") and not name.startswith("DDG_"):
            raise PermissionError(f"attribute {name!r} exists and is not the add-on's")
        if old.data_type == data_type and old.domain == domain:
            return old
        attributes.remove(old)
    return attributes.new(name=name, type=data_type, domain=domain)


def write_point_attribute(mesh, name: str, values: np.ndarray, data_type: str = "FLOAT"):
    """Write ``(n,)`` FLOAT or ``(n, 3)`` FLOAT_VECTOR values as a POINT attribute ``name`` (``ddg_*``)."""
    attr = _fresh_attribute(mesh.attributes, name, data_type, "POINT")
    key = "value" if data_type == "FLOAT" else "vector"
    attr.data.foreach_set(key, np.ascontiguousarray(values, np.float32).ravel())
    return attr


def write_face_attribute(mesh, name: str, values: np.ndarray, *, mask: np.ndarray | None = None,
                         data_type: str = "FLOAT"):
    """Write ``(p,)`` FLOAT values as a FACE (per-polygon) attribute ``name`` (``ddg_*``).

    With ``mask`` ``(p,)`` only those polygons change; the others keep the
    attribute's previous values (0 in a new attribute). Object Mode only.
    """
    attr = _fresh_attribute(mesh.attributes, name, data_type, "FACE")
    values = np.ascontiguousarray(values, np.float32).ravel()
    if mask is not None:
        old = np.empty(len(mesh.polygons), np.float32)
        attr.data.foreach_get("value", old)
        mask = np.asarray(mask, bool)
        old[mask] = values[mask]
        values = old
    attr.data.foreach_set("value", values)
    return attr


def write_color_attribute(mesh, name: str, rgba: np.ndarray, *, make_active: bool = True):
    """Write ``(n, 4)`` linear RGBA as a FLOAT_COLOR POINT colour attribute and make it the one displayed."""
    attr = _fresh_attribute(mesh.color_attributes, name, "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.ascontiguousarray(rgba, np.float32).ravel())
    if make_active:
        mesh.color_attributes.active_color = attr
        try:
            mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
        except AttributeError:
            pass
    return attr


# --- curves ------------------------------------------------------------------------------


def write_curve_object(name: str, polylines, *, collection=None, radius=None, tilt=None, existing=None):
    """Create (or refill) a curve object with one POLY spline per polyline.

    ``polylines`` is a list of ``(points (k, 3), closed)`` in local space;
    ``radius``/``tilt`` optional lists of ``(k,)`` arrays. Returns the object.
    """
    if existing is not None:
        curve = existing.data
        curve.splines.clear()
        obj = existing
    else:
        curve = bpy.data.curves.new(name, type="CURVE")
        curve.dimensions = "3D"
        obj = bpy.data.objects.new(name, curve)
        (collection or bpy.context.scene.collection).objects.link(obj)
    for i, (pts, closed) in enumerate(polylines):
        pts = np.asarray(pts, float)
        sp = curve.splines.new("POLY")
        sp.points.add(len(pts) - 1)
        co = np.column_stack([pts, np.ones(len(pts))]).astype(np.float32)
        sp.points.foreach_set("co", co.ravel())
        if radius is not None:
            sp.points.foreach_set("radius", np.asarray(radius[i], np.float32))
        if tilt is not None:
            sp.points.foreach_set("tilt", np.asarray(tilt[i], np.float32))
        sp.use_cyclic_u = bool(closed)
    return obj


# --- one named shape key (Willmore fairing) ----------------------------------------------


def write_shape_key(obj, name: str, positions: np.ndarray, value: float = 1.0):
    """Create or refill the shape key ``name`` with absolute positions ``(n, 3)`` (object space).

    The key is relative to the reference key (a ``Basis`` is created from the
    current mesh if the mesh has no keys) and gets ``value``; other keys are
    untouched. Returns the key block. Object Mode only (Edit Mode would
    overwrite it on exit).
    """
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    key = obj.data.shape_keys
    kb = key.key_blocks.get(name)
    if kb is None:
        kb = obj.shape_key_add(name=name, from_mix=False)
    flat = np.ascontiguousarray(positions, dtype=np.float32).ravel()
    if len(flat) != 3 * len(kb.data):
        raise ValueError(f"{len(flat) // 3} positions for {len(kb.data)} shape-key points")
    kb.data.foreach_set("co", flat)
    kb.relative_key = key.reference_key
    kb.mute = False
    kb.value = float(value)
    obj.data.update()
    return kb
