"""rl-zoo3's command lines with the TorsioRide ids registered.

``python -m rl_zoo3.train`` and ``python -m rl_zoo3.enjoy`` take ``--gym-packages torsioride_env``;
``rl_zoo3.record_video`` has no such option and cannot find ``TorsioRide-v0``.  This entry imports
the package (which registers the ids) and runs the rl-zoo3 verb with the remaining arguments::

    python -m torsioride_env.zoo record_video --algo sac --env TorsioRide-v0 -f logs -n 1000 -o videos
    python -m torsioride_env.zoo enjoy --algo sac --env TorsioRide-v0 -f logs -n 3000 --no-render
    python -m torsioride_env.zoo train --algo sac --env TorsioRide-v0 -conf agents/hyperparams/sac.yml

``record_video`` renders ``render_mode="rgb_array"`` frames (360 x 640, :mod:`torsioride_env.envs.render`)
at the control rate (100 frames/s by default) and writes an MP4 with moviepy.
"""

from __future__ import annotations

import sys

import torsioride_env  # noqa: F401  (registers the TorsioRide ids)

#: the rl-zoo3 modules this entry runs
VERBS = ("train", "enjoy", "record_video")


def main(argv=None) -> int:
    """Run ``rl_zoo3.<verb>`` as ``python -m`` would, with ``argv[1:]`` as its arguments."""
    import runpy

    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] not in VERBS:
        print(f"usage: python -m torsioride_env.zoo {{{','.join(VERBS)}}} [rl-zoo3 arguments]", file=sys.stderr)
        return 2
    verb, rest = argv[0], argv[1:]
    saved = sys.argv
    sys.argv = [f"rl_zoo3.{verb}", *rest]
    try:
        runpy.run_module(f"rl_zoo3.{verb}", run_name="__main__", alter_sys=True)
    except SystemExit as e:  # argparse's exits, --help
        return int(e.code or 0) if not isinstance(e.code, str) else 1
    finally:
        sys.argv = saved
    return 0


if __name__ == "__main__":
    sys.exit(main())
