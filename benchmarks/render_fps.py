"""Frames per second of offscreen renders (not a test).

Prints, for one pushed arm trial:

- ``frames``: frames drawn per second by :class:`armbench.render.Painter` (scene update, the paths
  and arrow, MuJoCo's render and read-back, the inset and the text), per camera;
- ``video``: the whole :func:`armbench.render.render_trial` to an ``.mp4`` (the trial's run, every
  frame, H.264 encoding), as wall time and frames per second of wall time.

Usage::

    MUJOCO_GL=egl python benchmarks/render_fps.py [--width 640 --height 480] [--frames 60]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: headless
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np

from armbench.render import Painter, frame_times, render_trial, replay_trial
from armbench.sim.embodiment import get_embodiment

TRIAL = ("linear", "Angle", "push", 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, default=30.0, help="video frame rate")
    parser.add_argument("--frames", type=int, default=60, help="frames timed per camera")
    parser.add_argument("--shadows", action="store_true")
    args = parser.parse_args()
    w, h = args.width, args.height

    tic = time.perf_counter()
    rep = replay_trial(*TRIAL)
    print(f"trial {' / '.join(map(str, TRIAL))} on the arm: {rep.duration:.2f} s of motion, "
          f"{len(rep.t)} steps, run + replay in {time.perf_counter() - tic:.2f} s")
    times = frame_times(rep.duration, args.fps)[: args.frames]
    print(f"\nframes at {w}×{h}{' with shadows' if args.shadows else ''} "
          f"({len(times)} per camera, after one warm-up frame):")
    for camera, inset in (("top", True), ("top", False), ("perspective", True),
                          ("closeup", False)):
        with Painter(get_embodiment(), w, h, camera, args.shadows, inset=inset) as painter:
            painter.frame(rep, 0.0)
            tic = time.perf_counter()
            prev = None
            for t in times:
                painter.frame(rep, float(t), since=prev)
                prev = float(t)
            fps = len(times) / (time.perf_counter() - tic)
        label = f"{camera}{' + inset' if inset else ''}"
        print(f"  {label:<20}{fps:7.1f} frames/s")

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "trial.mp4"
        n = len(frame_times(rep.duration, args.fps))
        tic = time.perf_counter()
        render_trial(*TRIAL, output=out, width=w, height=h, fps=args.fps, shadows=args.shadows)
        wall = time.perf_counter() - tic
        print(f"\nvideo: render_trial → {w}×{h} mp4, {n} frames at {args.fps:g} fps "
              f"({rep.duration:.2f} s real time): {wall:.1f} s wall, {n / wall:.1f} frames/s "
              f"overall, {out.stat().st_size / 1e6:.2f} MB")
    print(f"(numpy {np.__version__}; MUJOCO_GL={os.environ.get('MUJOCO_GL')})")


if __name__ == "__main__":
    main()
