"""The task of one configuration: outputs kept, observation layout and scales, the reward
terms and the episode metrics (a mixin of :class:`.core.RideCore`; the numpy reference of the
task, which the compiled kernel's ``post`` repeats for the default weights - tests/test_task.py).

Reward terms (each in ``info``; arrays over the rows of a batch), :meth:`RideTask.reward_and_metrics`:

* ``reward_comfort = -(1.96 a_wx^2 + 1.96 a_wy^2 + a_wz^2) / a_ref^2`` (``iso2631.COMFORT_WEIGHTS``),
* ``reward_rot = -w_rot (a_wroll^2 + a_wpitch^2) / a_ref^2``,
* ``reward_travel = -w_travel mean_i (bar_rot_i / SCALE_BAR_ROT)^2``,
* ``reward_rate = -w_rate mean_i (a_i - a_i,prev)^2``.

Units: SI (m/s^2, rad/s^2, rad, rad/s, m, m/s; damping N m s/rad)."""

from __future__ import annotations

import numpy as np

from .. import iso2631
from ..model import COORDS, SEAT_OUTPUTS
from ..spectral import EXPOSURE_HOURS

#: the output columns of the objectives, in this order, after every other output column:
#: the dynamic vertical force of tires 1-4 (N, upward on the axle) and the sprung-mass roll angle (rad)
OBJECTIVE_OUTPUTS = ("tire_dyn0", "tire_dyn1", "tire_dyn2", "tire_dyn3", "roll_angle")

OBS_CLIP = 10.0  # every scaled observation entry lies in [-OBS_CLIP, OBS_CLIP]
# fixed observation scales (SI unit per 1.0 of observation)
SCALE_ACC = 5.0  # m/s^2 (seat accelerometer and ISO filter outputs)
SCALE_ROT_ACC = 5.0  # rad/s^2 (ISO filter outputs of roll and pitch)
SCALE_RATE = 0.5  # rad/s (gyro, bar rates, angular velocities)
SCALE_AXLE_ACC = 20.0  # m/s^2 (axle accelerometers, "sensors" mode)
SCALE_BAR_ROT = 0.05  # rad (torsion bar relative rotation)
SCALE_POS = 0.05  # m (translations in "state" mode)
SCALE_ANG = 0.05  # rad (rotations in "state" mode)
SCALE_VEL = 0.5  # m/s (translational velocities in "state" mode)
_ROT_COORDS = {"phi", "theta"}


def _is_rot(coord: str) -> bool:
    return coord.split("_")[0] in _ROT_COORDS


class RideTask:
    """Output matrix, observation, reward terms and metrics of :class:`.core.RideCore`."""

    def _build_outputs(self):
        m, d, ns = self.model, self.d, self.ns
        c = d.cont
        n = m.n
        rows_x, rows_u, names = [], [], []  # output = x @ Ox + [w, tau_all8, fl] @ Ou
        # raw seat accelerations (5) first
        Ca, Da = c.Ca, c.Da  # Da columns: w (8), tau (8), f_lift (4)
        for k, a in enumerate(SEAT_OUTPUTS):
            rows_x.append(Ca[k]); rows_u.append(Da[k]); names.append(f"acc_{a}")
        z = np.zeros(20)
        Tm = m.T
        # (sensors) vertical acceleration of each suspended link's axle above its wheel: Jz qdd
        for i in self.links:
            rows_x.append(m.Jz[i] @ c.A[n:2 * n]); rows_u.append(m.Jz[i] @ c.B[n:2 * n])
            names.append(f"axle_acc{i}")
        for k, cname in enumerate(COORDS):  # q_full, qd_full
            r = np.zeros(ns); r[:n] = Tm[k]
            rows_x.append(r); rows_u.append(z); names.append(f"q_{cname}")
        for k, cname in enumerate(COORDS):
            r = np.zeros(ns); r[n:2 * n] = Tm[k]
            rows_x.append(r); rows_u.append(z); names.append(f"qd_{cname}")
        fo = d.filter_out
        for k in range(10):
            rows_x.append(fo[k]); rows_u.append(z)
            names.append(("iso_w_" if k < 5 else "iso_u_") + SEAT_OUTPUTS[k % 5])
        for b in self.bars:
            rows_x.append(d.bar_rot[b]); rows_u.append(z); names.append(f"rot_bar{b}")
        for b in self.bars:
            rows_x.append(d.bar_rate[b]); rows_u.append(z); names.append(f"rate_bar{b}")
        # the objectives (envs/objectives.py): dynamic vertical tire forces (simulate's own map,
        # the terrain input held over the last internal step like every output) and the roll angle
        for i in range(4):
            ru = np.zeros(20); ru[:8] = d.tire_force_w[i]
            rows_x.append(d.tire_force_x[i]); rows_u.append(ru); names.append(f"tire_dyn{i}")
        r = np.zeros(ns); r[:n] = Tm[COORDS.index("phi_s")]
        rows_x.append(r); rows_u.append(z); names.append("roll_angle")
        # keep only what the step needs (every output column costs a column of the fused product):
        # seat accelerations, the ISO filter outputs, the chassis-side bar rotation and rate of each
        # link, the gyro rates, and in "state" mode all of q, qd (the renderer reads the state: coords)
        keep = set([f"acc_{a}" for a in SEAT_OUTPUTS]
                   + ["qd_phi_s", "qd_theta_s"] + [nm for nm in names if nm.startswith("iso_")]
                   + ([f"axle_acc{i}" for i in self.links] if self.cfg.obs_mode == "sensors" else [])
                   + [f"rot_bar{b}" for b in self.bars[::2]] + [f"rate_bar{b}" for b in self.bars[::2]])
        if self.cfg.obs_mode == "state":
            keep |= {nm for nm in names if nm.startswith(("q_", "qd_"))}
        # column order: the observation's sources first (in observation order), then the ISO
        # signals, then the rest, so that a single vehicle's result reads contiguous runs
        rotc = [f"rot_bar{b}" for b in self.bars[::2]]
        ratec = [f"rate_bar{b}" for b in self.bars[::2]]
        iso = [f"iso_w_{a}" for a in SEAT_OUTPUTS] + [f"iso_u_{a}" for a in SEAT_OUTPUTS]
        if self.cfg.obs_mode == "sensors":
            first = (["acc_x", "acc_y", "acc_z", "qd_phi_s", "qd_theta_s"] + [f"axle_acc{i}" for i in self.links]
                     + rotc + ratec + iso)
        else:
            first = [f"q_{c}" for c in COORDS] + [f"qd_{c}" for c in COORDS] + iso
        last = OBJECTIVE_OUTPUTS  # one run of columns at the end (envs/objectives.py reads it)
        order = first + [nm for nm in names if nm in keep and nm not in first] + list(last)
        pos = {nm: i for i, nm in enumerate(names)}
        sel = [pos[nm] for nm in order]
        names = order
        Ox = np.array(rows_x).T[:, sel]  # (ns, n_out)
        Ou = np.array(rows_u).T[:, sel]  # (20, n_out)
        # input vector at the instant: [w (8), tau of the suspended bars (nb), f_lift (4)]
        Ou_red = np.vstack([Ou[:8], Ou[8:16][self.bars], Ou[16:20]])
        self.O = np.ascontiguousarray(np.vstack([Ox, Ou_red]))  # (ns + 8 + nb + 4, n_out)
        self.out_index = {nm: i for i, nm in enumerate(names)}
        oi = self.out_index
        self.i_acc = [oi[f"acc_{a}"] for a in SEAT_OUTPUTS]
        self.i_acc_idx = np.array(self.i_acc, dtype=np.intp)
        self.i_wu = [oi[f"iso_w_{a}"] for a in SEAT_OUTPUTS] + [oi[f"iso_u_{a}"] for a in SEAT_OUTPUTS]
        self.i_rotc = [oi[f"rot_bar{b}"] for b in self.bars[::2]]  # chassis-side bar of each link
        self.i_ratec = [oi[f"rate_bar{b}"] for b in self.bars[::2]]
        self._build_observation()

    def _build_observation(self):
        """Observation layout: names, source output columns, fixed scales (see the env docstring)."""
        oi = self.out_index
        L = [i + 1 for i in self.links]
        if self.cfg.obs_mode == "sensors":
            names = (["acc_x", "acc_y", "acc_z", "gyro_roll_rate", "gyro_pitch_rate"]
                     + [f"axle_acc_link{i}" for i in L]
                     + [f"bar_rot_link{i}" for i in L] + [f"bar_rate_link{i}" for i in L])
            src = (self.i_acc[:3] + [oi["qd_phi_s"], oi["qd_theta_s"]] + [oi[f"axle_acc{i}"] for i in self.links]
                   + self.i_rotc + self.i_ratec)
            scale = ([SCALE_ACC] * 3 + [SCALE_RATE] * 2 + [SCALE_AXLE_ACC] * self.nl + [SCALE_BAR_ROT] * self.nl
                     + [SCALE_RATE] * self.nl)
        else:
            names, src, scale = [], [], []
            for cname in COORDS:
                names.append(f"q_{cname}"); src.append(oi[f"q_{cname}"])
                scale.append(SCALE_ANG if _is_rot(cname) else SCALE_POS)
            for cname in COORDS:
                names.append(f"qd_{cname}"); src.append(oi[f"qd_{cname}"])
                scale.append(SCALE_RATE if _is_rot(cname) else SCALE_VEL)
            for k in range(10):
                a = SEAT_OUTPUTS[k % 5]
                names.append(("iso_w_" if k < 5 else "iso_u_") + a); src.append(self.i_wu[k])
                scale.append(SCALE_ROT_ACC if a in ("roll", "pitch") else SCALE_ACC)
        names += [f"damping_link{i}" for i in L]
        self.obs_names = names
        self.obs_src = np.array(src, dtype=int)
        self.n_meas = len(src)
        self.obs_scale = np.array(scale + [np.nan] * self.nl)  # damping entries: see ct_from_obs
        self.inv_scale = 1.0 / np.array(scale)
        assert self.obs_src.tolist() == list(range(self.n_meas))  # sources first (post relies on it)
        self.i_iso0 = self.i_wu[0]
        assert self.i_wu == list(range(self.i_iso0, self.i_iso0 + 10))
        assert self.i_rotc == list(range(self.i_rotc[0], self.i_rotc[0] + self.nl))  # (post reads a run)
        self.n_obs = len(names)

    def coords(self, x: np.ndarray) -> dict:
        """Generalised coordinates (model.COORDS, m and rad) of one state vector x (ns,)."""
        n = self.model.n
        q = self.model.T @ x[:n]
        return dict(zip(COORDS, q.tolist()))

    def observe(self, out: np.ndarray, c_app: np.ndarray) -> np.ndarray:
        o = np.empty((out.shape[0], self.n_obs), dtype=np.float32)
        nm = self.n_meas
        meas = o[:, :nm]  # the sources are out[:, :n_meas]; clipped after the (monotonic) cast
        np.multiply(out[:, :nm], self.inv_scale, out=meas, casting="same_kind")
        np.minimum(meas, np.float32(OBS_CLIP), out=meas)
        np.maximum(meas, np.float32(-OBS_CLIP), out=meas)
        u = (c_app - self.ct_min) * self.unit_slope
        u -= 1.0
        np.minimum(u, 1.0, out=u)
        np.maximum(u, -1.0, out=u)
        o[:, self.n_meas:] = u
        return o

    def reward_and_metrics(self, out, st, step_info):
        """Reward terms of this control step (arrays over rows); accumulates the episode sums."""
        cfg = self.cfg
        aw = out[:, self.i_wu]
        aw *= aw  # squares of the weighted (5) and unweighted (5) signals
        st.acc_w += aw
        rot = out[:, self.i_rotc]
        rot *= rot
        trav2 = rot[:, 0].copy()  # mean square over the links, summed in link order (as the kernel's post)
        for i in range(1, self.nl):
            trav2 += rot[:, i]
        trav2 *= self.inv_nl
        st.acc_travel += trav2
        st.acc_power += step_info["power"]
        wc = self.w_comfort  # elementwise (a matrix-vector product would round by batch size)
        comfort = aw[:, 0] * wc[0] + aw[:, 1] * wc[1] + aw[:, 2] * wc[2]
        zero = self._zeros(out.shape[0])
        r_rot = aw[:, 3:5].sum(axis=1) * (-cfg.w_rot / cfg.a_ref ** 2) if cfg.w_rot else zero
        r_trav = trav2 * (-cfg.w_travel / SCALE_BAR_ROT ** 2) if cfg.w_travel else zero
        r_rate = (_da(step_info) ** 2).mean(axis=1) * -cfg.w_rate if cfg.w_rate else zero
        reward = comfort + r_rot + r_trav + r_rate if (cfg.w_rot or cfg.w_travel or cfg.w_rate) else comfort
        return reward, dict(reward_comfort=comfort, reward_rot=r_rot, reward_travel=r_trav, reward_rate=r_rate)

    def _zeros(self, R):
        z = np.zeros(R)
        z.flags.writeable = False
        return z

    def metrics(self, out, st, step_info=None):
        n = np.maximum(st.ep, 1)[:, None]
        rms = np.sqrt(st.acc_w / n)
        av = iso2631.vector_sum(rms[:, 0], rms[:, 1], rms[:, 2])
        R = out.shape[0]
        travel_rms = np.sqrt(st.acc_travel / n[:, 0])
        return dict(
            rms=rms, a_v=av, A8=iso2631.a8(av, EXPOSURE_HOURS), travel_rms=travel_rms,
            travel={"rms_rad": travel_rms.copy(), "peak_rad": st.trav_peak[:R].copy(),  # (_common.travel_info)
                    "stop_hits": st.stop_hits[:R].sum(axis=1).astype(np.int64)}, stop_hits_link=self.stop_hits_link(st, R),
            mean_damper_power=st.acc_power / n[:, 0],
            damper_power=np.zeros(R) if step_info is None else step_info["power"],
            lift_off=np.zeros(R, dtype=bool) if step_info is None else step_info["lift"],
            bar_rot=out[:, self.i_rotc], ct_applied=st.c_app.copy(), seat_acc=out[:, self.i_acc],
            seat_iso=out[:, self.i_iso0:self.i_iso0 + 10].copy(),  # the ISO-weighted (5), band-limited (5) signals
            episode_time=st.ep * self.cfg.control_period)


def _da(step_info: dict) -> np.ndarray:
    """Change of the (clipped) action over the control step (the control-rate penalty's input)."""
    return step_info["a"] - step_info["a_prev"]
