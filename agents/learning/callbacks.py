"""SB3 callbacks of the shipped recipes (``callback:`` entries of agents/hyperparams/*.yml).

They are ordinary ``stable_baselines3`` callbacks with keyword arguments, so that rl-zoo3 builds
them from a YAML file exactly as ``train.py`` does::

    callback:
      - agents.learning.callbacks.InitActorOutput: {zero_mean: true, log_std: -3}
      - agents.learning.callbacks.ActorStepSize: {scale: 0.1, delay: 10000}

* :class:`InitActorOutput` (SAC, TD3): at the start of a *new* training (``num_timesteps == 0``;
  a resumed run keeps its weights) the actor's output layer is set so that the deterministic
  policy starts at u = 0 (``zero_mean``: for a residual agent, its base law exactly) and/or,
  SAC without gSDE, the exploration std before the tanh is ``exp(log_std)`` for every state
  (:func:`agents.learning.sb3.init_actor_output`).
* :class:`ActorStepSize` (SAC): the actor's and the entropy coefficient's learning rate is
  ``scale`` times the critic's (``learning_rate``), and 0 during the first ``delay`` gradient
  steps (critic warm-up on the data of the initial policy).  Implemented with torch's optimizer
  step hooks: the rate is scaled for each optimizer step and restored after it, so SB3's own
  schedule and the saved optimizer state are untouched.  Same losses, same updates as SAC; only
  the actor's step size differs.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback

from agents.learning.sb3 import init_actor_output


class InitActorOutput(BaseCallback):
    """Initialise the actor's output layer of a new model (module docstring)."""

    def __init__(self, zero_mean: bool = False, log_std: float | None = None, verbose: int = 0):
        super().__init__(verbose)
        self.zero_mean = bool(zero_mean)
        self.log_std = None if log_std is None else float(log_std)

    def _on_training_start(self) -> None:
        if self.model.num_timesteps == 0:

            init_actor_output(self.model, zero_mean=self.zero_mean, log_std=self.log_std)

    def _on_step(self) -> bool:
        return True


class ActorStepSize(BaseCallback):
    """Scale (and delay) the SAC actor's learning rate against the critic's (module docstring)."""

    def __init__(self, scale: float = 1.0, delay: int = 0, verbose: int = 0):
        super().__init__(verbose)
        self.scale = float(scale)
        self.delay = int(delay)
        if not (self.scale >= 0 and self.delay >= 0):
            raise ValueError(f"ActorStepSize: scale and delay must be >= 0, got {scale!r}, {delay!r}")
        self._handles = []

    def _init_callback(self) -> None:
        model = self.model
        if not hasattr(model, "actor") or not hasattr(model, "critic"):
            raise ValueError("ActorStepSize needs an actor-critic model with an actor optimizer (SAC)")
        for h in self._handles:
            h.remove()
        opts = [model.actor.optimizer]
        if getattr(model, "ent_coef_optimizer", None) is not None:
            opts.append(model.ent_coef_optimizer)
        self._handles = []
        for opt in opts:
            self._handles.append(opt.register_step_pre_hook(self._pre))
            self._handles.append(opt.register_step_post_hook(self._post))

    def factor(self) -> float:
        """The actor's learning-rate factor now (0 during the delay)."""
        return 0.0 if self.model._n_updates < self.delay else self.scale

    def _pre(self, opt, args, kwargs):
        f = self.factor()
        opt._torsioride_lr = [g["lr"] for g in opt.param_groups]
        for g in opt.param_groups:
            g["lr"] = g["lr"] * f

    @staticmethod
    def _post(opt, args, kwargs):
        for g, lr in zip(opt.param_groups, opt.__dict__.pop("_torsioride_lr", [])):
            g["lr"] = lr

    def _on_training_end(self) -> None:
        for h in self._handles:
            h.remove()
        self._handles = []

    def _on_step(self) -> bool:
        return True


#: the classes of the callback names a recipe may hold (agents.learning.recipes.CALLBACKS)
REGISTRY = {f"{__name__}.{c.__name__}": c for c in (InitActorOutput, ActorStepSize)}
