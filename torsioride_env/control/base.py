"""The controller interface: ``action = controller(obs)`` plus ``controller.reset()``.

``obs`` is one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)``; the action has the
matching shape ``(n_links,)`` / ``(N, n_links)`` in the environment's action space [-1, 1]."""

from __future__ import annotations

import numpy as np


# ---------------------------------------------------------------- controllers
class Controller:
    """Base class: a callable obs -> action with an optional reset()."""

    name = "controller"
    obs_mode: str | None = None  # None: any observation mode

    def reset(self) -> None:  # noqa: D401 - nothing to reset by default
        pass

    def __call__(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> dict:
        return {"name": self.name}

    def applied(self, action) -> None:
        """The environment action actually sent after this controller's last command, when a
        wrapper changed it (a residual policy): a controller whose state source predicts with the
        commanded damping (the Kalman filter of the ``sensors`` track) replaces its last command
        with this one, so that its estimate follows the vehicle that is really driven.  ``action``
        has the shape of the controller's last output."""
        src = getattr(self, "src", None)
        if src is not None:
            src.replace_last(np.asarray(self.to_ct(action), float))

class ConstantController(Controller):
    """Always the same action (e.g. the passive one)."""

    def __init__(self, action, name: str = "constant", extra: dict | None = None):
        self.action = np.asarray(action, dtype=np.float32)
        self.name = name
        self.extra = extra or {}

    def __call__(self, obs):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + self.action.shape).copy()

    def describe(self):
        return {"name": self.name, "action": self.action.tolist(), **self.extra}
