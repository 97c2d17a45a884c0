"""Every use of a dependency's private API, in one place, each with a public fallback.

* mink's compiled SE(3) helpers (``mink.lie._lie_ops_c``, private): the IK's
  inner loop calls them thousands of times per path; without them (another mink
  version, or ``MINK_DISABLE_NATIVE`` set, as mink itself honours) the same
  operations run through mink's public :class:`mink.lie.SE3` (slower, same
  numbers to rounding). pyproject bounds mink below the next major version.
* foxglove-sdk's native channel (``foxglove.Channel.base``, a ``foxglove._foxglove_py.BaseChannel``):
  a recording logs tens of thousands of pre-encoded messages, and the public
  :meth:`foxglove.Channel.log` spends a third of each call on type checks of
  the message; :func:`channel_logger` calls the native method it ends in
  (the same bytes), or the public one where a foxglove-sdk has no ``base``.
"""

from __future__ import annotations

import os
from types import ModuleType

import numpy as np
from mink.lie import SE3

from sawyer_trace.rotations import mat_to_quat

_se3: ModuleType | None
try:  # mink falls back to its Python Lie groups the same way
    if os.environ.get("MINK_DISABLE_NATIVE", ""):
        raise ImportError
    from mink.lie import _lie_ops_c as _se3
except ImportError:  # pragma: no cover - exercised only without mink's native extension
    _se3 = None

#: Whether mink's native SE(3) helpers are in use.
NATIVE_SE3 = _se3 is not None


def se3_rminus(target: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """``log(frame⁻¹ target)`` as a twist (6,), poses as ``[w x y z, x y z]`` (mink's ``SE3.minus``)."""
    if _se3 is not None:
        return _se3.se3_rminus(target, frame)
    return SE3(wxyz_xyz=target).minus(SE3(wxyz_xyz=frame))


def se3_jlog_tb(target: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The right Jacobian of log at ``target⁻¹ frame`` (6, 6) (mink's ``SE3.jlog``)."""
    if _se3 is not None:
        return _se3.se3_jlog(_se3.se3_inverse_multiply(target, frame))
    return (SE3(wxyz_xyz=target).inverse() @ SE3(wxyz_xyz=frame)).jlog()


def se3_frame_pose(xmat: np.ndarray, xpos: np.ndarray) -> np.ndarray:
    """A MuJoCo frame (row-major ``xmat`` (9,), ``xpos`` (3,)) as ``[w x y z, x y z]``."""
    if _se3 is not None:
        return _se3.xmat_xpos_to_wxyz_xyz(xmat, xpos)
    return np.concatenate([mat_to_quat(xmat), xpos])


def channel_logger(channel):
    """A callable ``log(data: bytes, log_time: int)`` that logs pre-encoded bytes on a ``foxglove.Channel``."""
    log = getattr(getattr(channel, "base", None), "log", None)
    if callable(log):
        return log
    return lambda data, log_time: channel.log(data, log_time=log_time)  # pragma: no cover - other SDKs
