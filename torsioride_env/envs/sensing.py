"""The sensors of the ``sensors`` observation track: noise, bias and delay.

Units: SI (m/s^2, rad/s, rad); the env's observation holds each value divided by its fixed
scale (``obs_scale``).  The ``state`` track is the *oracle*: exact and undelayed, none of this
applies to it.

What a skidder can carry, one entry per sensor (``obs_names``; links of the suspended axle(s)):

| group | entries | sensor (datasheet class) | noise rms | bias rms |
|---|---|---|---|---|
| ``acc`` | ``acc_x, acc_y, acc_z`` | cab-floor (seat base) MEMS accelerometer | 0.02 m/s^2 | 0.05 m/s^2 |
| ``gyro`` | ``gyro_roll_rate, gyro_pitch_rate`` | chassis MEMS gyro | 0.002 rad/s | 0.005 rad/s |
| ``axle_acc`` | ``axle_acc_link{i}`` | vertical accelerometer on the axle above wheel i | 0.05 m/s^2 | 0.1 m/s^2 |
| ``bar_rot`` | ``bar_rot_link{i}`` | link-rotation encoder (12 bit: quantum 1.5e-3 rad) | 4.4e-4 rad | 1e-3 rad |
| ``bar_rate`` | ``bar_rate_link{i}`` | bar-rate sensor (link gyro minus chassis gyro) | 0.003 rad/s | 0.007 rad/s |

Datasheet-typical values of industrial parts at the 100 Hz control rate (50 Hz bandwidth):
a MEMS accelerometer of 250-300 ug/sqrt(Hz) (e.g. ADXL345-class 0.02 m/s^2 rms) with a residual
offset after mounting calibration of 5 mg; an axle accelerometer of the robust +-16 g class
(noise density 0.7 mg/sqrt(Hz)), offset 10 mg; a gyro of 0.015 deg/s/sqrt(Hz) (0.1 deg/s rms)
with 0.3 deg/s bias instability; a 12-bit magnetic angle encoder (uniform quantisation error
q / sqrt(12)) with a 0.06 deg zero offset; the bar rate from two gyros (sqrt(2) x gyro).
Noise is white Gaussian, independent per entry and control instant; the bias is drawn once per
episode (Gaussian, the rms above) and held; the delay holds every measured entry back by
``sensor_delay`` control steps (default 1: the controller acts on the measurement of the previous
control instant; at reset the delay line is filled with the reset measurement).  The
``damping_link{i}`` entries (the applied damping, which the controller's own command and the
actuator model give) are exact.  Observation = clip(scaled delayed value + (bias + noise) / scale,
-10, 10).

Preview (``preview=True``, axle ``both``).  The rear axle meets the front axle's track
``tau = wheelbase / v`` later (2.45 s at 5 km/h with the 3.4 m wheelbase).  :class:`PreviewLine`
keeps the history of the front axle's measured entries (``axle_acc``, ``bar_rot``, ``bar_rate`` of
links 1 and 2, exactly as the observation gave them: noisy, biased, delayed) and appends, after
the ``damping_link`` entries, ``preview_points`` = K samples of each: entry
``preview_{name}_{k}`` (k = 1..K) is ``name`` as observed ``d_k = round(k tau / (K Tc))`` control
steps ago, i.e. what the front axle measured where the rear axle will be in ``tau - d_k Tc`` s
(``k = K``: about where it is now).  Same scale as the source entry.  At reset the history is filled
with the reset observation (the pre-roll is not recorded), so the preview carries information only
after ``d_k`` steps of the episode.

``sensor_noise`` and ``sensor_bias`` multiply the noise and the bias rms (0: none); all randomness
comes from the vehicle's seeded Generator (``reset(seed=...)``: the terrain first, then the bias,
then the noise, in blocks of NOISE_BLOCK control steps drawn ahead: :class:`SensorLine`).  The
corruption runs after the observation is built, for the whole batch in one call (the compiled
kernel's ``sense``, or numpy: the same float32 operations in the same order), so both paths and
the single and vector environments agree as their clean observations do.
"""

from __future__ import annotations

import numpy as np

from torsioride_env.envs.task import OBS_CLIP
from torsioride_env.terrain import kmh_to_ms

try:  # the optional compiled kernel (envs/_damper.c): its ``sense`` corrupts a whole batch in one call
    from . import _damper

    if not hasattr(_damper, "sense"):
        _damper = None  # pragma: no cover - a stale build of an older source
except ImportError:  # pragma: no cover - installed without a C compiler
    _damper = None

#: (noise rms, bias rms) per sensor group, SI (see the module docstring)
SENSOR_SPECS = {
    "acc": (0.02, 0.05),
    "gyro": (0.002, 0.005),
    "axle_acc": (0.05, 0.1),
    "bar_rot": (4.4e-4, 1e-3),
    "bar_rate": (0.003, 0.007),
}
#: control steps of noise drawn at once per vehicle
NOISE_BLOCK = 64


def sensor_group(name: str) -> str:
    """Sensor group of a measured ``sensors`` observation entry."""
    for g in ("axle_acc", "bar_rot", "bar_rate", "gyro", "acc"):
        if name.startswith(g):
            return g
    raise KeyError(f"no sensor group for observation entry {name!r}")


def sensor_rms(names, noise: float = 1.0, bias: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(noise rms, bias rms) in SI per measured entry ``names``, scaled by the multipliers."""
    spec = np.array([SENSOR_SPECS[sensor_group(n)] for n in names], float).reshape(-1, 2)
    return noise * spec[:, 0], bias * spec[:, 1]


class SensorLine:
    """Per-vehicle sensor state of a batch of ``rows`` vehicles: the delay line of the clean
    scaled measurements, the episode's bias and a block of noise (all scaled like the observation).

    ``nm`` measured entries (the first ``nm`` columns of the observation); ``scale`` their SI
    scales; ``noise_rms``, ``bias_rms`` in SI; ``delay`` control steps; ``kernel``: corrupt with
    the compiled kernel's ``sense`` (the same float32 operations as the numpy path).

    Stream semantics (what keeps a seed's observations fixed): at a reset the vehicle's Generator
    gives the bias (``nm`` normals, after the terrain), then at the reset observation and every
    NOISE_BLOCK control steps after it one block of ``(NOISE_BLOCK, nm)`` standard normals, drawn
    when the previous block is used up and consumed one row per control step; a block left at the
    episode end is dropped.  The delay line is a ring of ``delay`` slots per vehicle (no copy of
    the line per step); the noise blocks and the ring are allocated once, at construction."""

    def __init__(self, rows: int, scale, noise_rms, bias_rms, delay: int, clip: float, kernel: bool = False):
        inv = 1.0 / np.asarray(scale, float)
        self.nm = len(inv)
        self.noise = (np.asarray(noise_rms, float) * inv).astype(np.float32)
        self.bias_sd = (np.asarray(bias_rms, float) * inv).astype(np.float32)
        self.delay = int(delay)
        self.clip = np.float32(clip)
        self.active = bool(self.delay or self.noise.any() or self.bias_sd.any())
        self.has_noise = bool(self.noise.any())
        self.line = np.zeros((rows, max(self.delay, 1), self.nm), np.float32)  # ring of past values
        self.head = np.zeros(rows, np.int64)
        self.bias = np.zeros((rows, self.nm), np.float32)
        # the noise blocks, time-major (NOISE_BLOCK, rows, nm): a step of a batch whose rows are at the
        # same position reads one contiguous slab; the Generator's float64 normals, cast at use
        self.buf = np.zeros((NOISE_BLOCK, rows, self.nm))
        self._draw = np.zeros((NOISE_BLOCK, self.nm))
        self.pos = np.full(rows, NOISE_BLOCK, np.int64)
        self.rngs = [None] * rows
        self.rows = rows
        self._all = np.arange(rows)
        self._kernel = bool(kernel) and _damper is not None
        self._left = 0  # control steps every row can take before a noise block is used up

    def reset(self, rows, rngs, obs: np.ndarray) -> None:
        """New episodes of ``rows`` (their Generators ``rngs``) whose clean observation is ``obs``
        (len(rows), n_obs); draws the bias and fills the delay line.  ``obs`` is corrupted in place."""
        if not self.active:
            return
        rows = list(rows)
        for j, (r, g) in enumerate(zip(rows, rngs)):
            self.rngs[r] = g
            self.bias[r] = g.standard_normal(self.nm) * self.bias_sd if self.bias_sd.any() else 0.0
            self.line[r] = obs[j, :self.nm]
            self.head[r] = 0
            self.pos[r] = NOISE_BLOCK
        self._left = 0
        self._corrupt(np.asarray(rows), obs)

    def step(self, rows, obs: np.ndarray) -> None:
        """One control step of ``rows`` (None: every row, ``obs`` row i is vehicle i) with clean
        observation ``obs`` (corrupted in place)."""
        if not self.active:
            return
        if rows is None or len(rows) == self.rows:  # (rows given in full are 0 .. rows - 1)
            self._step_all(obs)
        else:
            self._left = 0
            self._corrupt(np.asarray(rows), obs)

    def _refill(self, rows) -> None:
        """A new noise block for every row of ``rows`` whose block is used up."""
        due = rows[self.pos[rows] >= NOISE_BLOCK]
        if not len(due):
            return
        d, buf, rngs = self._draw, self.buf, self.rngs
        for r in due.tolist():
            rngs[r].standard_normal(out=d)
            buf[:, r] = d
        self.pos[due] = 0

    def _step_all(self, obs: np.ndarray) -> None:
        if self.has_noise and self._left <= 0:  # some row may have used up its block: refill, recount
            self._refill(self._all)
            self._left = NOISE_BLOCK - int(self.pos.max())
        self._left -= 1
        if self._kernel:
            _damper.sense(obs, self.nm, self.line, self.head, self.delay, self.bias, self.buf, self.pos,
                    self.noise if self.has_noise else None, float(self.clip))
        elif self.rows == 1:  # one vehicle: basic indexing (the same float32 operations as _corrupt)
            nm = self.nm
            meas = obs[0, :nm]
            if self.delay:
                h = int(self.head[0])
                slot = self.line[0, h]
                clean = meas.copy()
                meas[:] = slot
                slot[:] = clean
                self.head[0] = (h + 1) % self.delay
            meas += self.bias[0]
            if self.has_noise:
                p = int(self.pos[0])
                meas += self.buf[p, 0].astype(np.float32) * self.noise
                self.pos[0] = p + 1
            np.clip(meas, -self.clip, self.clip, out=meas)
        else:
            self._corrupt(self._all, obs)

    def _corrupt(self, rows: np.ndarray, obs: np.ndarray) -> None:
        nm = self.nm
        clean = obs[:, :nm].copy()
        if self.delay:
            h = self.head[rows]
            obs[:, :nm] = self.line[rows, h]
            self.line[rows, h] = clean
            self.head[rows] = (h + 1) % self.delay
        meas = obs[:, :nm]
        meas += self.bias[rows]
        if self.has_noise:
            self._refill(rows)  # refill the noise blocks used up
            p = self.pos[rows]
            meas += self.buf[p, rows].astype(np.float32) * self.noise
            self.pos[rows] = p + 1
        np.clip(meas, -self.clip, self.clip, out=meas)


def core_sensor_rms(core) -> tuple[np.ndarray, np.ndarray]:
    """(noise rms, bias rms) in SI of the measured entries of a :class:`.core.RideCore` (zero on
    the oracle ``state`` track)."""
    if core.cfg.obs_mode != "sensors":
        return np.zeros(core.n_meas), np.zeros(core.n_meas)
    return sensor_rms(core.obs_names[:core.n_meas], core.cfg.sensor_noise, core.cfg.sensor_bias)


def sensor_line(core, rows: int) -> SensorLine:
    """A fresh :class:`SensorLine` for ``rows`` vehicles of ``core``: noise, bias and delay of the
    ``sensors`` track (inactive on the oracle ``state`` track)."""

    nm, cfg = core.n_meas, core.cfg
    if cfg.obs_mode != "sensors":
        return SensorLine(rows, np.ones(nm), np.zeros(nm), np.zeros(nm), 0, OBS_CLIP)
    noise, bias = core_sensor_rms(core)
    return SensorLine(rows, core.obs_scale[:nm], noise, bias, cfg.sensor_delay, OBS_CLIP,
                      kernel=core.kernel)



#: front-axle measured signals the preview records (links 1 and 2)
PREVIEW_SIGNALS = ("axle_acc", "bar_rot", "bar_rate")


def preview_delays(cfg, wheelbase: float) -> np.ndarray:
    """Delays (control steps, ascending, >= 1) of the K = ``cfg.preview_points`` preview samples:
    ``round(k tau / (K Tc))``, ``tau = wheelbase / v`` (m, m/s)."""

    K = cfg.preview_points
    tau_steps = wheelbase / kmh_to_ms(cfg.speed_kmh) / cfg.control_period
    return np.maximum(np.rint(np.arange(1, K + 1) * tau_steps / K).astype(np.int64), 1)


class PreviewLine:
    """History of ``src`` observation columns of ``rows`` vehicles; :meth:`reset` and :meth:`step`
    return the preview entries (len(rows), len(delays) x len(src)), ordered source-major
    (all delays of the first source, then the next)."""

    def __init__(self, rows: int, src, delays):
        self.src = np.asarray(src, np.int64)
        self.delays = np.asarray(delays, np.int64)
        self.depth = int(self.delays.max()) + 1
        self.n = len(self.src) * len(self.delays)
        self.hist = np.zeros((rows, self.depth, len(self.src)), np.float32)
        self.head = np.zeros(rows, np.int64)  # slot of the newest sample

    def reset(self, rows, obs: np.ndarray) -> np.ndarray:
        rows = np.asarray(rows)
        self.hist[rows] = obs[:, None, self.src]
        self.head[rows] = 0
        return self._read(rows)

    def step(self, rows, obs: np.ndarray) -> np.ndarray:
        rows = np.asarray(rows)
        h = (self.head[rows] + 1) % self.depth
        self.hist[rows, h] = obs[:, self.src]
        self.head[rows] = h
        return self._read(rows)

    def _read(self, rows) -> np.ndarray:
        slots = (self.head[rows][:, None] - self.delays[None, :]) % self.depth  # (R, K)
        vals = self.hist[rows[:, None], slots]  # (R, K, n_src)
        return np.ascontiguousarray(np.swapaxes(vals, 1, 2)).reshape(len(rows), self.n)


def preview_layout(core) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(names, source columns, scales, delays) of the preview entries of ``core`` (empty without
    ``preview``)."""
    cfg = core.cfg
    if not cfg.preview:
        return [], np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
    names = list(core.obs_names)
    src = [names.index(f"{g}_link{i}") for g in PREVIEW_SIGNALS for i in (1, 2)]
    delays = preview_delays(cfg, core.params.wheelbase)
    K = len(delays)
    pnames = [f"preview_{names[j]}_{k}" for j in src for k in range(1, K + 1)]
    scale = np.repeat(np.asarray(core.obs_scale, float)[src], K)
    return pnames, np.asarray(src, np.int64), scale, delays


def preview_line(core, rows: int) -> PreviewLine | None:
    """A fresh :class:`PreviewLine` for ``rows`` vehicles of ``core`` (None without ``preview``)."""
    if not core.cfg.preview:
        return None
    _, src, _, delays = preview_layout(core)
    return PreviewLine(rows, src, delays)
