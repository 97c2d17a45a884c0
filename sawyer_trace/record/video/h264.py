"""The H.264 writer: frames encoded by libx264 through PyAV and muxed into ``video.mp4``.

yuv420p, constant rate factor ``output.crf``, ``preset=veryfast``, ``tune=zerolatency``, no B-frames, a
keyframe every second with SPS/PPS repeated on it, one thread (the same bytes on every machine). Every
encoded access unit (Annex B) goes into the MP4 (moov atom in front: ``movflags=+faststart``) and back
to the caller. :func:`to_yuv420p` converts a frame read back from OpenGL into the encoder's planes (the
render workers do it, so the main process only encodes).
"""

from __future__ import annotations

import contextlib
import fractions
import sys
from collections.abc import Iterable
from pathlib import Path

import av
import numpy as np

from sawyer_trace.atomic import atomic_path, is_write_error
from sawyer_trace.errors import WriteFailed


class H264Writer:
    """Encodes RGB frames to H.264 (yuv420p) and muxes them into an MP4 with the moov atom first.

    :meth:`write` returns the Annex B access unit of the frame (SPS/PPS on every keyframe).
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float, crf: int = 23):
        rate = fractions.Fraction(fps).limit_denominator(1001)
        self.time_base = 1 / rate
        keyint = max(1, int(round(fps)))
        encoder = av.CodecContext.create("libx264", "w")
        encoder.width, encoder.height, encoder.pix_fmt = width, height, "yuv420p"
        encoder.time_base, encoder.framerate = self.time_base, rate
        encoder.gop_size, encoder.max_b_frames = keyint, 0
        encoder.options = {"preset": "veryfast", "tune": "zerolatency", "crf": str(crf), "threads": "1",
                           "x264-params": f"repeat-headers=1:bframes=0:scenecut=0:keyint={keyint}:min-keyint={keyint}"}
        encoder.open()
        self._encoder = encoder
        self.path = Path(path)
        self.failed = False  # a write failed: close() discards the file
        stack = contextlib.ExitStack()
        self._stack: contextlib.ExitStack | None = stack
        tmp = stack.enter_context(atomic_path(path))
        self._container = av.open(str(tmp), "w", format="mp4", options={"movflags": "+faststart"})
        stream = self._container.add_stream("h264", rate=rate)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.time_base = self.time_base
        self._stream = stream
        self.frames = 0

    def write(self, rgb: np.ndarray) -> list[bytes]:
        """Encode one frame ``(height, width, 3)`` uint8 RGB; returns the access units it produced."""
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24").reformat(format="yuv420p")
        return self._encode(frame)

    def write_yuv(self, planes: np.ndarray) -> list[bytes]:
        """Encode one yuv420p frame.

        Its planes are stacked as ``(height * 3 / 2, width)`` uint8 (see :func:`to_yuv420p`).
        """
        return self._encode(av.VideoFrame.from_ndarray(planes, format="yuv420p"))

    def _encode(self, frame: av.VideoFrame) -> list[bytes]:
        frame.pts = self.frames
        frame.time_base = self.time_base
        self.frames += 1
        return self._mux(self._encoder.encode(frame))

    def _mux(self, packets: Iterable[av.Packet]) -> list[bytes]:
        out = []
        for packet in packets:
            out.append(bytes(packet))
            packet.stream = self._stream
            try:
                self._container.mux(packet)
            except OSError as error:  # a full disk: one line naming video.mp4, and no half-written file
                if not is_write_error(error):
                    raise
                self.failed = True
                raise WriteFailed.from_os_error(self.path, error) from None
        return out

    def close(self, keep: bool = True) -> list[bytes]:
        """Flush the encoder and finish the file (moved into place when ``keep``, else removed);
        returns the access units still in the encoder."""
        if self._stack is None:
            return []
        stack, self._stack = self._stack, None
        if not keep or self.failed:
            with contextlib.suppress(Exception):
                self._container.close()
            stack.__exit__(RuntimeError, RuntimeError("discarded"), None)  # removes the unfinished file
            return []
        try:
            rest = self._mux(self._encoder.encode(None))
            self._container.close()
        except BaseException:
            stack.__exit__(*sys.exc_info())
            raise
        stack.close()
        return rest


def to_yuv420p(rgba_bottom_up: np.ndarray) -> np.ndarray:
    """yuv420p planes ``(height * 3 / 2, width)`` of an RGBA read-back whose row 0 is the bottom one."""
    top_down = np.ascontiguousarray(rgba_bottom_up[::-1])
    return av.VideoFrame.from_ndarray(top_down, format="rgba").reformat(format="yuv420p").to_ndarray()
