"""Controllers of the torsional dampers, beside the physics they act on.

One interface (:class:`~torsioride_env.control.base.Controller`: ``action = controller(obs)``
plus ``reset()``), built from an environment by :func:`make_controller`:

* :mod:`~torsioride_env.control.face` - the environment's public face as the controllers see it;
* :mod:`~torsioride_env.control.laws` - passive, skyhook (two-state, continuous), groundhook, ADD, mixed SH-ADD;
* :mod:`~torsioride_env.control.best_constant` - the best constant damping (frequency domain);
* :mod:`~torsioride_env.control.lqr` - clipped-optimal LQR: ``clipped_lqr`` (oracle), ``lqg`` (Kalman filter);
* :mod:`~torsioride_env.control.observer` - the oracle state decoder and the Kalman filter of the sensors;
* :mod:`~torsioride_env.control.mpc` - the semi-active MPC (a box QP per step, OSQP);
* :mod:`~torsioride_env.control.horizon`, :mod:`~torsioride_env.control.nmpc` - the horizon model (forward and adjoint,
  compiled or numpy) and ``nmpc`` / ``nmpc_preview``, the long-horizon semi-active MPC on the exact model;
* :mod:`~torsioride_env.control.preview` - ``preview_lqg``: ``lqg`` with the rear axle's wheelbase preview;
* :mod:`~torsioride_env.control.registry` - the names, their observation tracks and :func:`make_controller`.
"""

from torsioride_env.control.base import ConstantController, Controller
from torsioride_env.control.registry import BUILTIN, CLASSIC, TRACKS, controller_obs_mode, make_controller

__all__ = ["BUILTIN", "CLASSIC", "TRACKS", "ConstantController", "Controller", "controller_obs_mode", "make_controller"]
