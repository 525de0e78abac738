"""The moment arms' derivatives dL/dθ from the OpenSim wrist model, for the exact stiffness.

The joint stiffness K = -dT/dθ = Σ L²·k - Σ F^M·dL/dθ (``workshop_lib.model.stiffness``)
needs how each moment arm changes with the angle about the same axis: ∂L_flex/∂flexion for
the flexion stiffness and ∂L_dev/∂deviation for the deviation stiffness. Without a model the
chain fits L(θ) along the task's flexion angle (a degree-8 Chebyshev polynomial), which is
worst at the ±1.2 rad ends where the wrist sits a quarter of the time, and cannot give the
derivative about deviation at all (the deviation angle is 0 throughout a flexion task).

Here each derivative is a central difference of OpenSim's own moment arm,
(L(q + h) - L(q - h)) / 2h with h = 1e-4 rad (1e-3 rad gives the same stiffness), taken on the
checked grid of :func:`.geometry.checked_trajectory` (nodes every 0.01 rad of flexion
and their midpoints, cubic splines, checked at every midpoint to 1e-7 m/rad, refined or
computed directly where the check misses). The result is cached on disk, keyed by the model
file's bytes and the angles, so a second run costs a file read.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.caches import caches_enabled, keep_in_cache, user_cache_dir
from ..data.formats import ALL_MUSCLES, EXTENSOR_MUSCLES, FLEXOR_MUSCLES
from .geometry import WristModel, checked_trajectory

#: Half-step (rad) of the central difference of OpenSim's moment arms.
SLOPE_STEP_RAD = 1e-4
#: Largest interpolation error accepted on the grid (m/rad). The geometric term's error is
#: about Σ F^M times this: with Σ F^M < 3000 N, under 3e-3 N·m/rad (2 % of the workshop's
#: largest |K| is 0.1 N·m/rad); 1e-7 costs 20 % more time for no visible change.
SLOPE_TOLERANCE_M_PER_RAD = 1e-6
#: The muscles whose derivatives are computed: the ones an EMG group drives. The intrinsic
#: hand muscles get no activation, so F^M = 0 and their term is 0 whatever dL/dθ is; leaving
#: them out saves 44 % of the OpenSim calls. Their columns are NaN.
SLOPE_MUSCLES = tuple(name for name in ALL_MUSCLES
                      if name in FLEXOR_MUSCLES or name in EXTENSOR_MUSCLES)
#: Bump when the computation changes: older cache files are then ignored.
CACHE_VERSION = 1


class SlopeModel:
    """The wrist model seen through its moment arms' derivatives, in the interface of
    :class:`.geometry.WristModel` that :func:`checked_trajectory` uses: two
    quantities per muscle, ∂L_flex/∂flexion and ∂L_dev/∂deviation (m/rad)."""

    quantity_names = ("dL_flex_dflexion", "dL_dev_ddeviation")
    unit = "m/rad"

    def __init__(self, model: WristModel, step_rad: float = SLOPE_STEP_RAD,
                 muscles=SLOPE_MUSCLES):
        self.model = model
        self.muscles = tuple(muscles)
        #: Column in the wrist model of each of :attr:`muscles`.
        self._columns = [model.muscles.index(name) for name in self.muscles]
        self.step = step_rad
        self._pose = (0.0, 0.0)
        self._cache = {}

    def prepare(self):
        """The wrist model's :meth:`~.geometry.WristModel.prepare`, before workers fork."""
        self.model.prepare()

    def set_pose(self, flexion, deviation):
        """Remember the pose: each derivative poses the model on both sides of it."""
        self._pose = (float(flexion), float(deviation))

    def _arms(self, kind, flexion, deviation, indices):
        self.model.set_pose(flexion, deviation)
        return np.array([self.model.quantity(kind, self._columns[i]) for i in indices])

    def _slopes(self, kind, indices):
        """Central differences about flexion (kind 0) or deviation (kind 1) at the pose."""
        f, d = self._pose
        h = self.step
        if kind == 0:
            upper, lower = self._arms(1, f + h, d, indices), self._arms(1, f - h, d, indices)
        else:
            upper, lower = self._arms(2, f, d + h, indices), self._arms(2, f, d - h, indices)
        return (upper - lower) / (2 * h)

    def quantity(self, kind, index):
        """One derivative (m/rad) of muscle ``index`` at the pose of :meth:`set_pose`."""
        return float(self._slopes(kind, [index])[0])

    def geometry(self, flexion, deviation, cache=True):
        """Both derivatives of the 43 muscles at one pose, shape (2, 43), m/rad."""
        key = (float(flexion), float(deviation))
        if cache and key in self._cache:
            return self._cache[key].copy()
        self.set_pose(flexion, deviation)
        everyone = range(len(self.muscles))
        values = np.array([self._slopes(0, everyone), self._slopes(1, everyone)])
        self._cache[key] = values
        return values.copy()


@dataclass
class MomentArmSlopes:
    """dL/dθ of the 43 muscles at every sample of a trajectory, and where it came from.

    Columns of muscles outside :data:`SLOPE_MUSCLES` (the intrinsic hand muscles) are NaN.
    """

    flexion: np.ndarray                  # (N,) rad, the poses' flexion angles
    deviation: np.ndarray                # (N,) rad, the poses' deviation angles
    dL_flex_dflexion: np.ndarray         # (N, 43) m/rad
    dL_dev_ddeviation: np.ndarray        # (N, 43) m/rad
    model_path: str
    method: str
    poses: int
    error_estimate: float                # m/rad, largest grid check kept
    seconds: float
    from_cache: bool


def cache_root():
    """The slopes' cache folder (see :mod:`workshop_lib.data.caches`)."""
    return user_cache_dir("moment_arm_slopes")


def _cache_key(model_path, flexion, deviation, method, tolerance, step_rad):
    digest = hashlib.sha256()
    digest.update(Path(model_path).read_bytes())
    for angles in (flexion, deviation):
        digest.update(np.ascontiguousarray(angles, dtype=np.float64).tobytes())
    digest.update(f"{CACHE_VERSION} {method} {tolerance!r} {step_rad!r}".encode())
    return digest.hexdigest()[:24]


def moment_arm_slopes(model_path, flexion, deviation, *, model: WristModel | None = None,
                      method="grid", tolerance=SLOPE_TOLERANCE_M_PER_RAD,
                      step_rad=SLOPE_STEP_RAD, cache_dir=None, progress=False
                      ) -> MomentArmSlopes:
    """∂L_flex/∂flexion and ∂L_dev/∂deviation (m/rad) from OpenSim at every sample's angles.

    Parameters
    ----------
    model_path : str or Path
        The OpenSim wrist model (.osim).
    flexion, deviation : ndarray, shape (N,)
        The wrist angles (rad) that produced the dataset's lMT and moment arms.
    model : WristModel, optional
        An already loaded model of ``model_path``.
    method : {'grid', 'distinct', 'per-sample'}
        As in :func:`.geometry.trajectory_geometry`.
    tolerance : float
        Largest grid interpolation error (m/rad) before refining.
    step_rad : float
        Half-step of the central difference (rad).
    cache_dir : str or Path, optional
        Where results are kept (default :func:`cache_root`); ``False`` for no cache (as is
        ``WORKSHOP_CACHE=0``).

    Returns
    -------
    MomentArmSlopes
    """
    started = time.perf_counter()
    flexion = np.asarray(flexion, dtype=np.float64).reshape(-1)
    deviation = np.asarray(deviation, dtype=np.float64).reshape(-1)
    if model is None:
        model = WristModel(model_path)     # checks the file and the package: one-line errors
    path = None
    if cache_dir is not False and caches_enabled():
        folder = Path(cache_dir) if cache_dir is not None else cache_root()
        key = _cache_key(model_path, flexion, deviation, method, tolerance, step_rad)
        path = folder / f"{key}.npz"
        if path.is_file():
            with np.load(path) as stored:
                return MomentArmSlopes(
                    flexion, deviation, stored["dL_flex_dflexion"], stored["dL_dev_ddeviation"],
                    str(model_path), str(stored["method"]), int(stored["poses"]),
                    float(stored["error_estimate"]), time.perf_counter() - started, True)
    slope_model = SlopeModel(model, step_rad)
    computed, info = checked_trajectory(slope_model, flexion, deviation, method, None,
                                        tolerance, progress)
    values = np.full((flexion.shape[0], 2, len(model.muscles)), np.nan)
    values[:, :, slope_model._columns] = computed
    result = MomentArmSlopes(flexion, deviation, values[:, 0], values[:, 1], str(model_path),
                             info["method"], info["poses"], info.get("error_estimate_m", 0.0),
                             time.perf_counter() - started, False)
    if path is not None:             # an unwritable cache folder: the result, just not kept
        keep_in_cache(path, lambda handle: np.savez(
            handle, dL_flex_dflexion=result.dL_flex_dflexion,
            dL_dev_ddeviation=result.dL_dev_ddeviation, method=result.method,
            poses=result.poses, error_estimate=result.error_estimate))
    return result
