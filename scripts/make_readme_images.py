"""Redraw the two pictures of the README from a run of the package itself.

    MUJOCO_GL=egl python scripts/make_readme_images.py [--out docs/images]

Runs the coins scenario (video at a low frame rate, no MCAP) in a temporary folder, then writes
``run_frame.png``, the video's last frame (the arm over the photo, the traced trail drawn in), and
``path_xy.png``, the run's X-Y plot (the coin boundaries against the traced path), both scaled down
for the README. About 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import tempfile
from collections import deque
from pathlib import Path

import av
import cv2
import numpy as np

import sawyer_trace as st

REPO = Path(__file__).resolve().parents[1]


def last_frame(video: Path) -> np.ndarray:
    """The last frame of an MP4 as an (H, W, 3) RGB array."""
    with av.open(str(video)) as container:
        frames = deque(container.decode(video=0), maxlen=1)
    if not frames:
        raise SystemExit(f"{video}: no frames")
    return frames[0].to_ndarray(format="rgb24")


def write_png(path: Path, rgb: np.ndarray, width: int) -> Path:
    """``rgb`` scaled to ``width`` pixels (area averaging), as a compressed PNG."""
    height = round(rgb.shape[0] * width / rgb.shape[1])
    small = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(small, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise SystemExit(f"{path}: could not write the PNG")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "images", help="folder for the two PNGs")
    parser.add_argument("--scenario", default="coins", help="scenario to run (default: coins)")
    args = parser.parse_args()
    loaded = st.load_scenario(args.scenario, {"output.mcap": False, "output.fps": 2.0})
    with tempfile.TemporaryDirectory() as tmp:
        result = st.run_scenario(loaded, tmp)
        if not result.outcome.ok:
            raise SystemExit(f"the run failed: {result.outcome.reason}")
        video = Path(tmp) / "video.mp4"
        if not video.is_file():
            raise SystemExit("no video.mp4 (no offscreen OpenGL here? try MUJOCO_GL=egl)")
        plot = Path(tmp) / "plots" / "path_xy.png"
        frame = write_png(args.out / "run_frame.png", last_frame(video), 480)
        xy = write_png(args.out / "path_xy.png", cv2.cvtColor(cv2.imread(str(plot)), cv2.COLOR_BGR2RGB), 480)
    for path in (frame, xy):
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
