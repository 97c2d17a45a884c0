"""How well a run traced its shape (``summary.json``): tracking and shape error, and with the pen force and ink.

* :mod:`~sawyer_trace.metrics.tracking`: :class:`RunMetrics`, the subscriber that reduces every chunk;
* :mod:`~sawyer_trace.metrics.contact`: :class:`ContactMetrics`, the ``contact`` keys;
* :mod:`~sawyer_trace.metrics.ink`: :class:`InkTrace`, where the pen laid ink;
* :mod:`~sawyer_trace.metrics.stats`: :class:`Stat`, a running RMS and maximum.
"""

from sawyer_trace.metrics.contact import INK_TOLERANCE, ContactMetrics
from sawyer_trace.metrics.ink import InkTrace
from sawyer_trace.metrics.tracking import RunMetrics

__all__ = ["INK_TOLERANCE", "ContactMetrics", "InkTrace", "RunMetrics"]
