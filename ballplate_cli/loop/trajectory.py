"""The result of one closed-loop simulation, and its file format (``.npz`` + JSON metadata)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ballplate_cli.atomic import atomic_write

STATUSES = ("stable", "diverged", "off_plate", "solver_failed")
ARRAY_FIELDS = ("t", "state", "integral", "torque", "torque_cmd", "torque_ff", "torque_fb",
                "setpoint", "desired", "sliding")


@dataclass
class Trajectory:
    """Time histories of one run (N samples, one per integration step).

    Attributes
    ----------
    t : (N,) s
    state : (N, 8) plant state in order (1.2) [m, m/s, rad, rad/s, ...]
    integral : (N, 2) integrated position errors [m s] (int e_x, int e_y)
    torque : (N, 2) applied torques [T_beta, T_gamma] after saturation [N m]
    torque_cmd : (N, 2) commanded torques before saturation [N m]
    torque_ff : (N, 2) T_hat: feed-forward torque (feedforward) or nullifying torque (sliding mode) [N m]
    torque_fb : (N, 2) T_tilde: error-feedback torque (feedforward: T = T_hat - T_tilde; integral:
        the whole law; sliding mode: switching torque, T = T_hat + T_tilde) [N m]
    setpoint : (N, 8) smoothed setpoint vector in state order [x_s, x_s_dot, beta_s, ...]
    desired : (N, 2) un-smoothed desired ball position [m]
    sliding : (N, 2) sliding variables s1, s2 (zeros for other controllers) [m/s]
    status : str, one of ``STATUSES``
    failure_time : float or None [s]
    meta : dict, the resolved configuration and the options used
    """

    t: np.ndarray
    state: np.ndarray
    integral: np.ndarray
    torque: np.ndarray
    torque_cmd: np.ndarray
    torque_ff: np.ndarray
    torque_fb: np.ndarray
    setpoint: np.ndarray
    desired: np.ndarray
    sliding: np.ndarray
    status: str = "stable"
    failure_time: float | None = None
    meta: dict = field(default_factory=dict)

    @property
    def error_xy(self) -> np.ndarray:
        """(N, 2) position errors e_x = x_s - x, e_y = y_s - y (Table 3.1) [m]."""
        return np.column_stack([self.setpoint[:, 0] - self.state[:, 0], self.setpoint[:, 4] - self.state[:, 4]])

    def save(self, path: str | os.PathLike) -> Path:
        """Write to ``path`` (``.npz``) atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"status": self.status, "failure_time": self.failure_time, "meta": self.meta}
        arrays = {k: getattr(self, k) for k in ARRAY_FIELDS}
        atomic_write(path, lambda fh: np.savez_compressed(
            fh, meta_json=np.array(json.dumps(meta, default=_json_default)), **arrays))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Trajectory":
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta_json"]))
            arrays = {k: z[k] for k in ARRAY_FIELDS}
        return cls(**arrays, status=meta["status"], failure_time=meta["failure_time"], meta=meta["meta"])


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o)}")
