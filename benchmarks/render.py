#!/usr/bin/env python
"""Cost of ``env.render()`` (rgb_array): median ms per frame over N frames, one frame per
control step, after a warm-up (the first frame draws the static background).

    python benchmarks/render.py [--frames 200] [--axle both] [--png frame.png]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200, help="frames timed (default 200)")
    ap.add_argument("--axle", default="both", help="front, rear or both (default both)")
    ap.add_argument("--png", default=None, help="also save the last frame as a PNG")
    a = ap.parse_args(argv)
    if a.frames < 1:
        ap.error(f"--frames must be >= 1, got {a.frames}")
    import gymnasium as gym

    import torsioride_env  # noqa: F401

    env = gym.make("TorsioRide-v0", axle=a.axle, render_mode="rgb_array", episode_s=None)
    env.reset(seed=0)
    act = env.unwrapped.passive_action()
    for _ in range(5):  # warm-up: background, caches
        env.step(act)
        env.render()
    times, step_times = [], []
    for _ in range(a.frames):
        t0 = time.perf_counter()
        env.step(act)
        t1 = time.perf_counter()
        img = env.render()
        times.append(time.perf_counter() - t1)
        step_times.append(t1 - t0)
    ms = 1e3 * np.array(times)
    print(f"render(): median {statistics.median(ms):.2f} ms/frame (p10 {np.percentile(ms, 10):.2f}, "
          f"p90 {np.percentile(ms, 90):.2f}) over {a.frames} frames of {img.shape} {img.dtype}; "
          f"env.step() median {1e3 * statistics.median(step_times):.3f} ms")
    if a.png:
        from matplotlib.image import imsave

        imsave(a.png, img)
        print(f"wrote {a.png}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
