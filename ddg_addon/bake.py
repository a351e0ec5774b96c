"""The bake runner every simulation operator shares.

A bake is a :class:`BakeJob`: a stepping solver (a generator that yields the
positions of one frame per ``next``) plus a writer (shape keys, PC2, curve
keys). Two drivers run the same job:

* ``execute()`` — synchronous, the whole bake at once (``blender -b``,
  scripts, the CLI); progress goes to stdout in the background and to the
  window manager's progress bar otherwise;
* ``invoke()`` — modal in the UI: one time slice of frames per timer tick,
  the viewport stays live, Esc cancels and keeps every finished frame.

Cancellation in either mode keeps what was finished: the writer is closed
with the frames written so far. Code (tests, pipelines) can watch frames and
cancel through :func:`add_frame_listener` (a listener ``fn(job, frame)`` may
call ``job.request_cancel()``); Ctrl+C in a headless bake does the same.
"""

from __future__ import annotations

import sys
import time
from typing import Callable, Iterator

import bpy

__all__ = ["BakeError", "BakeJob", "Progress", "BakeOperatorMixin", "add_frame_listener", "remove_frame_listener",
           "notify_frame_listeners", "bake_all", "scene_frames"]

_listeners: list[Callable] = []


def add_frame_listener(fn: Callable) -> None:
    """Call ``fn(job, frame)`` after every baked frame (all bakes, both drivers)."""
    if fn not in _listeners:
        _listeners.append(fn)


def remove_frame_listener(fn: Callable) -> None:
    if fn in _listeners:
        _listeners.remove(fn)


def notify_frame_listeners(job, frame) -> None:
    """Tell every listener that ``job`` finished ``frame`` (custom jobs call this after each unit)."""
    for fn in list(_listeners):
        fn(job, frame)


class BakeError(Exception):
    """A user-facing error raised while preparing a bake (nothing has changed yet)."""


class Progress:
    """Progress for long work: the window manager's bar and status text in the UI,
    one line per step (at most ~100 lines) on stdout in the background."""

    def __init__(self, context, label: str, total: int):
        self.label, self.total = label, max(int(total), 1)
        self.background = bpy.app.background
        self.wm = context.window_manager if context is not None else None
        self.workspace = getattr(context, "workspace", None)
        self.stride = max(1, self.total // 100)
        self.t0 = time.perf_counter()
        if not self.background and self.wm is not None:
            self.wm.progress_begin(0, self.total)
        self._status(0)

    def _status(self, done: int):
        text = f"DDG {self.label}: {done}/{self.total}"
        if self.background:
            if done % self.stride == 0 or done == self.total:
                print(f"{text} ({100.0 * done / self.total:.0f}%, {time.perf_counter() - self.t0:.1f} s)", flush=True)
        elif self.workspace is not None:
            try:
                self.workspace.status_text_set(text + "  (Esc to cancel)")
            except (AttributeError, RuntimeError):
                pass

    def update(self, done: int):
        if not self.background and self.wm is not None:
            self.wm.progress_update(done)
        self._status(done)

    def end(self):
        if not self.background and self.wm is not None:
            self.wm.progress_end()
            if self.workspace is not None:
                try:
                    self.workspace.status_text_set(None)
                except (AttributeError, RuntimeError):
                    pass


class BakeJob:
    """One bake: ``frames[0]`` holds the initial state, each later frame one solver yield.

    Parameters
    ----------
    label : shown in progress and reports.
    frames : absolute scene frames to write, ascending (``frame_start..frame_end``).
    initial : positions written at ``frames[0]`` (the rest state).
    steps : iterator yielding positions for ``frames[1:]`` in order (solvers'
        ``iter_frames()`` generators), each an array the writer accepts.
    writer : object with ``write(frame, positions)``, ``finish() -> frames`` and
        optionally ``abort()``.
    closing_reports : optional callable returning ``[(level, message)]`` once the bake is over
        (what the solver found while it ran, e.g. steps that did not converge); reported before the
        summary.
    """

    def __init__(self, label: str, frames: list[int], initial, steps: Iterator, writer, closing_reports=None):
        self.closing_reports = closing_reports
        self.label = label
        self.frames = list(frames)
        self.initial = initial
        self.steps = iter(steps)
        self.writer = writer
        self.done = 0  # frames written
        self.cancelled = False
        self.error: str | None = None
        self._cancel_requested = False

    @property
    def total(self) -> int:
        return len(self.frames)

    def request_cancel(self) -> None:
        self._cancel_requested = True

    def step(self) -> bool:
        """Write the next frame; returns False when the bake is over (done, cancelled or failed)."""
        if self._cancel_requested:
            self.cancelled = True
            return False
        if self.done >= self.total:
            return False
        frame = self.frames[self.done]
        try:
            data = self.initial if self.done == 0 else next(self.steps)
        except StopIteration:
            return False
        except Exception as exc:  # a solver failure mid-bake: keep the finished frames
            self.error = f"{type(exc).__name__}: {exc}"
            return False
        self.writer.write(frame, data)
        self.done += 1
        notify_frame_listeners(self, frame)
        if self._cancel_requested:
            self.cancelled = True
            return False
        return self.done < self.total

    def finish(self) -> list[int]:
        """Close the writer with the frames written; returns them."""
        return self.writer.finish()

    def summary(self, frames_written: list[int]) -> tuple[str, str]:
        """``(report level, message)`` for the operator's report."""
        n = len(frames_written)
        rng = f"frames {frames_written[0]}–{frames_written[-1]}" if n else "no frames"
        if self.error:
            return "ERROR", f"{self.label}: stopped by an error after {n} of {self.total} frames ({rng} kept): {self.error}"
        if self.cancelled:
            return "WARNING", f"{self.label}: cancelled, kept {n} of {self.total} frames ({rng})"
        return "INFO", f"{self.label}: baked {n} frames ({rng})"


class BakeOperatorMixin:
    """Mixin for bake operators: subclasses implement ``build_job(context) -> BakeJob``.

    ``build_job`` gathers inputs, validates (raise :class:`BakeError` or a
    solver's ``ValueError`` subclass: reported, nothing changed) and creates
    the solver and writer. ``extra_reports`` (list of ``(level, msg)``) set by
    ``build_job`` are reported at the end.
    """

    _timer = None
    _job: BakeJob | None = None
    _progress: Progress | None = None
    time_slice = 1.0 / 30.0

    def _build(self, context):
        self.extra_reports = []
        try:
            return self.build_job(context)
        except (BakeError, ValueError, KeyError, PermissionError, RuntimeError) as exc:
            self.report({"ERROR"}, str(exc).strip("'\""))
            return None

    def _finish(self, context, job: BakeJob):
        frames = job.finish()
        level, msg = job.summary(frames)
        late = list(job.closing_reports()) if job.closing_reports is not None else []
        for lvl, m in getattr(self, "extra_reports", []) + late:
            self.report({lvl}, m)
        self.report({level}, msg)
        if bpy.app.background:
            print(msg, flush=True)
        context.view_layer.update()
        return {"FINISHED"} if frames else {"CANCELLED"}

    def execute(self, context):
        job = self._build(context)
        if job is None:
            return {"CANCELLED"}
        progress = Progress(context, job.label, job.total)
        try:
            while job.step():
                progress.update(job.done)
        except KeyboardInterrupt:
            job.cancelled = True
        finally:
            progress.update(job.done)
            progress.end()
        return self._finish(context, job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        job = self._build(context)
        if job is None:
            return {"CANCELLED"}
        from .prefs import preferences

        prefs = preferences(context)
        if prefs is not None:
            self.time_slice = prefs.modal_time_slice_ms / 1000.0
        self._job = job
        self._progress = Progress(context, job.label, job.total)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.request_cancel()
            job.cancelled = True
            return self._end_modal(context)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        t0 = time.perf_counter()
        running = True
        while running and time.perf_counter() - t0 < self.time_slice:
            running = job.step()
        self._progress.update(job.done)
        if not running:
            return self._end_modal(context)
        return {"RUNNING_MODAL"}

    def _end_modal(self, context):
        context.window_manager.event_timer_remove(self._timer)
        self._progress.end()
        result = self._finish(context, self._job)
        self._job = None
        for area in context.screen.areas if context.screen else []:
            area.tag_redraw()
        return result

    def cancel(self, context):  # Blender calls this when the modal operator is aborted (e.g. file load)
        if self._job is not None:
            self._job.cancelled = True
            self._end_modal(context)


def bake_all(context, objects=None) -> list[tuple]:
    """Run every registered simulation on every object that enables it, synchronously.

    Returns ``[(object name, entry label, result set), ...]``; the CLI turns a
    CANCELLED result into a non-zero exit code.
    """
    from .registry import bake_entries

    results = []
    objects = list(context.scene.objects) if objects is None else objects
    for obj in objects:
        for entry in bake_entries():
            if not entry.is_enabled(obj):
                continue
            group, name = entry.operator.split(".")
            op = getattr(getattr(bpy.ops, group), name)
            with context.temp_override(active_object=obj, object=obj, selected_objects=[obj]):
                try:
                    result = op("EXEC_DEFAULT")
                except RuntimeError as exc:  # the operator reported an error
                    print_err(f"DDG bake {entry.label} on {obj.name}: {exc}")
                    result = {"CANCELLED"}
            results.append((obj.name, entry.label, result))
    return results


def scene_frames(scene) -> list[int]:
    """``[frame_start, …, frame_end]`` of the scene (at least one frame)."""
    return list(range(scene.frame_start, max(scene.frame_end, scene.frame_start) + 1))


def print_err(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
