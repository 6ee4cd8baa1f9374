"""The registry of the built-in controllers: names, the observation track each runs on, and
:func:`make_controller` (the only module that imports the concrete controllers).

``obs`` may be one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)`` (one row per vehicle
of the vector environment); the action has the matching shape ``(n_links,)`` / ``(N, n_links)``
in the environment's action space [-1, 1] (affine to each link's torsional damping
``[Ct_min, Ct_max]``).  Every controller is built from an environment (single or vector) by
``make_controller(name, env)`` and may declare the observation mode it needs
(``Controller.obs_mode``: ``None`` = any, ``"state"`` = the full-state observation).
"""

from __future__ import annotations

from torsioride_env.control.base import Controller
from torsioride_env.control.best_constant import best_constant
from torsioride_env.control.laws import SemiActiveLaw, passive
from torsioride_env.control.lqr import ClippedLQR
from torsioride_env.control.mpc import SemiActiveMPC
from torsioride_env.control.nmpc import NMPC as NonlinearMPC
from torsioride_env.control.preview import PreviewLQG

CLASSIC = ("skyhook_onoff", "skyhook", "groundhook", "add", "mixed", "clipped_lqr", "lqg")

#: baselines with the wheelbase preview of the rear terrain (torsioride_env.control.preview)
PREVIEW = ("preview_lqg",)

#: causal long-horizon MPC on the exact discrete model (torsioride_env.control.nmpc)
NMPC = ("nmpc", "nmpc_preview")
BUILTIN = ("passive", "best_constant") + CLASSIC + ("mpc",) + PREVIEW + NMPC

#: the evaluation tracks: the realistic sensor set (default) and the oracle full state
TRACKS = ("sensors", "state")

def make_controller(name: str, env) -> Controller:
    """A built-in controller for an environment (see :data:`BUILTIN`)."""
    if name == "passive":
        return passive(env)
    if name == "best_constant":
        return best_constant(env)
    if name == "clipped_lqr":
        return ClippedLQR(env)
    if name == "lqg":
        return ClippedLQR(env, estimator=True)
    if name == "preview_lqg":

        return PreviewLQG(env)
    if name == "mpc":

        return SemiActiveMPC(env)
    if name in NMPC:
        return NonlinearMPC(env, preview=name == "nmpc_preview")
    if name in CLASSIC:
        return SemiActiveLaw(env, name)
    raise ValueError(f"unknown controller {name!r}; choose from {', '.join(BUILTIN)} (or --policy)")

def controller_obs_mode(name: str, track: str | None = None) -> str | None:
    """The observation mode ``name`` runs on when the evaluation track is ``track``: the oracle
    ``state`` for ``clipped_lqr``, ``sensors`` for ``lqg``, otherwise the track (None: the
    controller's own choice, the environment's default)."""
    if name == "clipped_lqr":
        return "state"
    if name in ("lqg", "preview_lqg"):
        return "sensors"
    return track
