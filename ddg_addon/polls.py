"""Shared ``poll()`` checks: the active object's type and mode, with the message Blender shows."""

from __future__ import annotations


def active_object_poll(cls, context, types, what: str, modes=("OBJECT",),
                       mode_message: str = "Switch to Object Mode to bake") -> bool:
    """True when the active object is one of ``types`` in one of ``modes`` (``Object.mode`` values;
    ``modes=None`` accepts any mode).

    Otherwise sets ``cls.poll_message_set`` to "Select <what>" or ``mode_message``.
    """
    obj = context.active_object
    if obj is None or obj.type not in types:
        cls.poll_message_set(f"Select {what}")
        return False
    if modes is not None and obj.mode not in modes:
        cls.poll_message_set(mode_message)
        return False
    return True
