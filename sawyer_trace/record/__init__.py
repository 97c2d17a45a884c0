"""Recordings of a run, as simulation subscribers: ``run.mcap`` (Foxglove), ``video.mp4``, ``ink.png``, ``plots/``.

:func:`sawyer_trace.record.recorders.make_recorders` builds the ones the scenario's ``[output]`` section
enables (and ``ink.png`` with the pen), each a :class:`~sawyer_trace.record.base.Recorder`; the runner
hands them every chunk of the run and then calls ``close(summary)`` on each, in
list order (the video first, so its last frames reach the MCAP before that file
is finished). ``close`` returns the files written; it also runs when the run
failed (``summary`` is then None) or was interrupted, and leaves complete files
or none.

:func:`sawyer_trace.record.reader.load_recording` reads a ``run.mcap`` back
into numpy arrays.

This ``__init__`` imports nothing, so that a render worker that imports the video's modules loads only them.
"""
