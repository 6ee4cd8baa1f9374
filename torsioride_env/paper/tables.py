"""The paper's published numbers (Chai, Rakheja, Shangguan): Tables 1 and 2, the modes it names.

Units: translational rms in m/s^2, rotational rms in rad/s^2, frequencies in Hz.  Axis order
(x, y, z, roll, pitch) = :data:`torsioride_env.model.SEAT_OUTPUTS`.
"""

from __future__ import annotations

from ..model import SEAT_OUTPUTS

AXES = SEAT_OUTPUTS
CONFIGS = ("front", "rear", "both")

#: Table 2: [load][suspension] -> unweighted / weighted rms (x, y, z, roll, pitch), a_v, A(8)
PAPER_TABLE2 = {
    "unloaded": {
        "front": {"unweighted": (0.64, 0.93, 1.03, 0.79, 0.74), "weighted": (0.53, 0.83, 0.66, 0.40, 0.39), "a_v": 1.53, "A8": 1.08},
        "rear": {"unweighted": (0.81, 1.18, 1.14, 0.83, 0.85), "weighted": (0.70, 1.01, 0.70, 0.41, 0.42), "a_v": 1.86, "A8": 1.32},
        "both": {"unweighted": (0.62, 0.77, 0.63, 0.47, 0.68), "weighted": (0.52, 0.71, 0.47, 0.28, 0.34), "a_v": 1.33, "A8": 0.94},
    },
    "loaded": {
        "front": {"unweighted": (0.55, 0.85, 0.96, 0.74, 0.72), "weighted": (0.46, 0.79, 0.62, 0.43, 0.42), "a_v": 1.42, "A8": 1.00},
        "rear": {"unweighted": (0.73, 1.02, 1.13, 0.81, 0.78), "weighted": (0.65, 0.92, 0.66, 0.48, 0.49), "a_v": 1.71, "A8": 1.21},
        "both": {"unweighted": (0.65, 0.71, 0.68, 0.43, 0.75), "weighted": (0.55, 0.65, 0.49, 0.25, 0.39), "a_v": 1.28, "A8": 0.91},
    },
}
#: Table 1: rear-suspended loaded vehicle, model column (and the field measurement)
PAPER_TABLE1 = {
    "model": {"unweighted": (0.79, 1.15, 1.13, 0.84, 0.79), "weighted": (0.68, 0.85, 0.66, 0.52, 0.55), "a_v": 1.66, "A8": 1.17},
    "measured": {"unweighted": (0.85, 1.26, 1.00, 0.79, 0.74), "weighted": (0.75, 0.95, 0.60, 0.56, 0.52), "a_v": 1.80, "A8": 1.27},
}
#: modes named in the text: vertical (bounce) mode per set-up; roll and pitch resonances 0.9-1 Hz
PAPER_MODES = {"z": {"front": 2.1, "rear": 2.1, "both": 1.8}, "roll": (0.9, 1.0), "pitch": (0.9, 1.0)}
#: the paper's loaded/unloaded A(8) ratio per set-up (Table 2)
PAPER_LOAD_RATIO = {s: PAPER_TABLE2["loaded"][s]["A8"] / PAPER_TABLE2["unloaded"][s]["A8"] for s in CONFIGS}


def table_dict(row: dict) -> dict:
    """A table row as {"unweighted": {axis: v}, "weighted": {axis: v}, "a_v", "A8"}."""
    return {"unweighted": dict(zip(AXES, row["unweighted"])), "weighted": dict(zip(AXES, row["weighted"])),
            "a_v": row["a_v"], "A8": row["A8"]}
