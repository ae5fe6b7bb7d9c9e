"""Design inputs and result of the offline periodic optimal reference (plain dataclasses)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from ballplate_cli.model.params import PlantParameters

#: Plant models the offline problem can be posed on.
DESIGN_MODELS = ("coupled", "linear")
#: Bump when the discretization or objective changes, so old cache entries are not reused.
FORMULATION_VERSION = 1


@dataclass(frozen=True)
class TrackingDesign:
    """Everything the periodic optimal reference depends on.

    Parameters
    ----------
    n, d : int
        Rose curve selectors (ERRATA item 1).
    r : float
        Rose radius [m].
    period : float
        T_r [s]; the reference is periodic with this period.
    params : PlantParameters
        Plant parameters used for the design (``torque_max`` sets the torque bound).
    model : {'coupled', 'linear'}
        Dynamics the reference obeys: the coupled nonlinear model (1.1) or the linear (1.19).
    axle_order : {'beta_outer', 'gamma_outer'}
        Geometry of the coupled model.
    margin : float
        Fraction of ``torque_max`` kept for the feedback: |T| <= torque_max (1 - margin).
        ``None`` bound (unconstrained torque) when ``saturate`` is False.
    saturate : bool
        Impose the torque bound at all (False: the exact-tracking problem, for tests).
    n_intervals : int
        Collocation intervals per period (the stored grid has this many points).
    torque_rate_weight : float
        Regularization: weight of the mean squared torque rate [mm^2 / (N m / s)^2] added to the
        mean squared tracking error [mm^2]. Small, so exact tracking stays (almost) exact.
    tol : float
        IPOPT's convergence tolerance.
    max_iter : int
        IPOPT's iteration limit.
    """

    n: int = 2
    d: int = 1
    r: float = 0.15
    period: float = 6.0
    params: PlantParameters = field(default_factory=PlantParameters)
    model: str = "coupled"
    axle_order: str = "beta_outer"
    margin: float = 0.1
    saturate: bool = True
    n_intervals: int = 200
    torque_rate_weight: float = 1e-9
    tol: float = 1e-9
    max_iter: int = 1000

    def __post_init__(self) -> None:
        if self.model not in DESIGN_MODELS:
            raise ValueError(f"optimal_tracking design model must be one of "
                             f"{', '.join(DESIGN_MODELS)}, got {self.model!r}")
        if not 0.0 <= self.margin < 1.0:
            raise ValueError(f"optimal_tracking margin must be in [0, 1), got {self.margin!r}")
        if self.n_intervals < 8:
            raise ValueError("optimal_tracking needs n_intervals >= 8")
        if self.period <= 0 or self.r <= 0:
            raise ValueError("rose r and period must be > 0")

    @property
    def torque_bound(self) -> float:
        """|T| bound of the reference [N m] (inf when ``saturate`` is False)."""
        return self.params.torque_max * (1.0 - self.margin) if self.saturate else float("inf")

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["params"] = self.params.as_dict()
        d["formulation"] = FORMULATION_VERSION
        return d

    def key(self) -> str:
        """Hash of every input (and the formulation version): the disk-cache key."""
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:32]

    def replace(self, **changes) -> "TrackingDesign":
        return dataclasses.replace(self, **changes)


@dataclass
class OptimalReference:
    """One period of the optimal reference on the grid t_k = k T_r / N, k = 0..N-1.

    Attributes
    ----------
    t : ndarray (N,)
        Grid times [s]; the point after the last is t = T_r, equal to the first (periodic).
    state : ndarray (N, 8)
        [x, x_dot, beta, beta_dot, y, y_dot, gamma, gamma_dot] (SI).
    torque : ndarray (N, 2)
        [T_beta, T_gamma] [N m]; linear in time between grid points.
    period : float
        T_r [s].
    status : str
        ``"solved"`` or ``"failed"``.
    message : str
        IPOPT's return status (e.g. ``Solve_Succeeded``, ``Maximum_Iterations_Exceeded``).
    objective : float
        Final objective: mean squared tracking error over the grid [mm^2] plus regularization.
    rms_error : float
        RMS distance of the reference ball position from the curve over the grid [m].
    max_error : float
        Largest such distance [m].
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall time of the solve (0 when loaded from the cache) [s].
    key : str
        Cache key of the design.
    from_cache : bool
        True when loaded from disk.
    """

    t: np.ndarray
    state: np.ndarray
    torque: np.ndarray
    period: float
    status: str
    message: str
    objective: float
    rms_error: float
    max_error: float
    iterations: int = 0
    solve_time: float = 0.0
    key: str = ""
    from_cache: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "solved"

    @property
    def peak_torque(self) -> float:
        return float(np.max(np.abs(self.torque))) if self.torque.size else float("nan")
