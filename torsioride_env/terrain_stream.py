"""Chunked terrain synthesis: a four-wheel input of any length in bounded memory.

Units and conventions as in :mod:`torsioride_env.terrain` (SI: m, s; wheels [FL, FR, RL, RR]);
each block is a record of :func:`torsioride_env.terrain.synthesize`.
"""

from __future__ import annotations

import math

import numpy as np

from .terrain import TerrainSpec, _check_speed, _check_wheelbase, synthesize


class TerrainStream:
    """Four-wheel terrain input of any length, synthesised block by block in bounded memory.

    Block ``b`` holds the samples ``b L .. (b + 1) L`` (``L = block_samples``; ``L + 1`` samples,
    the last one repeated as the first of the next block), time ``t = sample * dt``.  Each block
    is an independent record of :func:`synthesize` (drawn from ``rng`` in block order; same
    generator state -> identical stream), joined to the previous one by a power-complementary
    cross-fade over ``overlap`` samples at the start of the block::

        z(t) = cos(theta) z_prev(t) + sin(theta) z_new(t),  theta = pi/2 (u - sin(2 pi u) / (2 pi)),
        u = clip((t - t_b) / T_o, 0, 1)   (theta' = 0 at both ends of the cross-fade)

    The two records are independent with the same statistics, so every sample has exactly the
    target variance and the left/right coherency (and the front/rear relation) of a single
    record; the rear wheels use the cross-fade delayed by ``tau = wheelbase / speed`` (the cross-fade
    is a place on the track), so ``rear(t) = front(t - tau)`` holds everywhere up to the constant
    offsets of the mean removal of :func:`synthesize`.  ``zdot`` is the exact time derivative of the
    joined ``z`` (it includes the cross-fade's ``theta'`` terms), so the stream is continuous and
    continuously differentiable across block boundaries.  The price: content at wavelengths longer than the block
    is decorrelated across blocks (the power spectrum is smoothed over ~1 / (L dt) Hz; its integral,
    the variance, is unchanged).  Memory: one block and the tail of the previous record.
    """

    def __init__(self, spec: TerrainSpec, speed: float, dt: float, wheelbase: float, rng: np.random.Generator,
                 block_samples: int, overlap_samples: int):
        self.spec, self.speed, self.dt, self.wheelbase, self.rng = spec, _check_speed(speed), dt, wheelbase, rng
        self.L = int(block_samples)
        self.n_over = int(overlap_samples)
        if not 1 <= self.n_over < self.L:
            raise ValueError(f"overlap_samples must be in [1, block_samples), got {overlap_samples!r}")
        self.tau_s = _check_wheelbase(wheelbase) / self.speed / dt  # rear delay, samples
        # a record covers the block, the cross-fade into the next one, and its rear delay
        self.n_rec = self.L + self.n_over + int(math.ceil(self.tau_s)) + 2
        self.block = 0
        self._tail = None  # (z, zdot) of the previous record from its sample L on

    def _record(self):
        r = synthesize(self.spec, self.speed, (self.n_rec - 1) * self.dt, self.dt, self.wheelbase, self.rng)
        return r.z, r.zdot

    def next_block(self) -> tuple[np.ndarray, np.ndarray]:
        """(z, zdot), each (L + 1, 4) [FL, FR, RL, RR]: samples b L .. (b + 1) L of block b."""
        z, zd = self._record()
        n = self.L + 1
        if self._tail is None:  # the first block: the first record alone
            out_z, out_zd = z[:n].copy(), zd[:n].copy()
        else:  # the cross-fade region (front and rear), then the new record alone
            pz, pzd = self._tail
            m = len(pz)
            i = np.arange(m, dtype=float)[:, None]
            s = (i - np.array([0.0, 0.0, self.tau_s, self.tau_s])) / self.n_over  # (m, 4) ramp position
            s = np.clip(s, 0.0, 1.0)
            th = 0.5 * np.pi * (s - np.sin(2.0 * np.pi * s) / (2.0 * np.pi))  # theta' = 0 at both ends
            c, sn = np.cos(th), np.sin(th)
            dth = (0.5 * np.pi / (self.n_over * self.dt)) * (1.0 - np.cos(2.0 * np.pi * s))  # theta' (1/s)
            out_z, out_zd = z[:n].copy(), zd[:n].copy()
            out_z[:m] = c * pz + sn * z[:m]
            out_zd[:m] = c * pzd + sn * zd[:m] + dth * (c * z[:m] - sn * pz)
        self._tail = (z[self.L:].copy(), zd[self.L:].copy())
        self.block += 1
        return out_z, out_zd
