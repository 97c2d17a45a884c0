"""Compatibility: :class:`TaskPath` and :class:`Kind` live in :mod:`sawyer_trace.pathtypes`."""

from sawyer_trace.pathtypes import Kind, TaskPath, trace_segments

__all__ = ["Kind", "TaskPath", "trace_segments"]
