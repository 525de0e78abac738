"""The geometry's slopes from the OpenSim wrist model, for the stiffness of ``run --osim``.

The joint stiffness K = -dT/dθ of the model's torque T = Σ L·F^M(l^M), at fixed activation and
with a rigid tendon (dl^M = dl^MT), is, by the chain rule (``workshop_lib.model.stiffness``):

    K = Σ (-dl^MT/dθ)·L·k  -  Σ F^M·dL/dθ

so it needs, about each axis, the slope of every muscle-tendon length and of every moment
arm. (-dl^MT/dθ is not OpenSim's moment arm L for every muscle: for FPL, whose path moves with
a coupled coordinate, 0.6 mm against 19.9 mm at θ = 0.96 rad; writing the active term as
Σ L²·k is off by that much.)

Each slope is a central difference of OpenSim's own length or moment arm, (q(θ + h) -
q(θ - h)) / 2h, with h = 1e-3 rad: below about 1e-3 rad the model's paths are not smooth
(wrapping surfaces: FDPM's moment arm jumps from -0.66 to -7.2 mm within ±1e-4 rad, EDM's
length by 0.08 mm at θ = 0.60304 rad), so a smaller step measures those jumps, not a slope.
Every slope is also taken with the steps h/10 and 2h, a decade and more of steps (issue 32:
a kink that both h and 2h straddle gives them the same slope, while h/10 sees it; at sample
1520 of the workshop's data the deviation stiffness from h = 1e-4 and 1e-3 rad was 0.42
N·m/rad apart, unflagged by h and 2h): where the stiffness from any of them differs from the
step h's by more than the chain's stated tolerance, the path is not smooth at that sample,
and the sample is flagged rather than trusted (``model.chain``). The slopes are computed on the
checked grid of :func:`.geometry.checked_trajectory` (nodes every 0.01 rad of the angle that
varies and their midpoints, cubic splines, checked at every midpoint, refined or computed
directly where the check misses) and cached on disk, keyed by the model file's bytes, the
angles and the steps, so a second run costs a file read.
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

#: Half-step (rad) of the central differences: the smallest the paths bear (module docstring).
SLOPE_STEP_RAD = 1e-3
#: Largest interpolation error accepted on the grid (m/rad). The geometric term's error is
#: about Σ F^M times this: with Σ F^M < 3000 N, under 3e-3 N·m/rad.
SLOPE_TOLERANCE_M_PER_RAD = 1e-6
#: The muscles whose slopes are computed: the ones an EMG group drives. The intrinsic hand
#: muscles get no activation, so F^M = k = 0 and their terms are 0 whatever the slopes are;
#: leaving them out saves 44 % of the OpenSim calls. Their columns are NaN.
SLOPE_MUSCLES = tuple(name for name in ALL_MUSCLES
                      if name in FLEXOR_MUSCLES or name in EXTENSOR_MUSCLES)
#: The slopes, in the order of :attr:`SlopeModel.quantity_names` for one step: (name, the
#: WristModel quantity differentiated (0 lMT, 1 L_flex, 2 L_dev), the axis (0 flexion,
#: 1 deviation)).
SLOPES = (("dlMT_dflexion", 0, 0), ("dL_flex_dflexion", 1, 0),
          ("dlMT_ddeviation", 0, 1), ("dL_dev_ddeviation", 2, 1))
#: Suffix of the same slopes taken with twice the step (a smoothness check).
CHECK_SUFFIX = "_2h"
#: The smoothness checks: each suffix and its step as a multiple of h, across a decade.
CHECK_STEPS = {CHECK_SUFFIX: 2.0, "_tenth_h": 0.1}
#: Bump when the computation changes: older cache files are then ignored.
CACHE_VERSION = 3


class SlopeModel:
    """The wrist model seen through its slopes, in the interface of
    :class:`.geometry.WristModel` that :func:`checked_trajectory` uses: the quantities of
    :data:`SLOPES` per muscle (m/rad), with the step h, then again with each step of
    :data:`CHECK_STEPS`."""

    unit = "m/rad"

    def __init__(self, model: WristModel, step_rad: float = SLOPE_STEP_RAD,
                 muscles=SLOPE_MUSCLES):
        self.model = model
        self.muscles = tuple(muscles)
        #: Column in the wrist model of each of :attr:`muscles`.
        self._columns = [model.muscles.index(name) for name in self.muscles]
        self.step = step_rad
        self.quantity_names = tuple([name for name, _, _ in SLOPES]
                                    + [name + suffix for suffix in CHECK_STEPS
                                       for name, _, _ in SLOPES])
        #: The step of each block of len(SLOPES) quantities, in h.
        self._multiples = (1.0, *CHECK_STEPS.values())
        self._pose = (0.0, 0.0)
        self._cache: dict = {}

    def prepare(self):
        """The wrist model's :meth:`~.geometry.WristModel.prepare`, before workers fork."""
        self.model.prepare()

    def set_pose(self, flexion, deviation):
        """Remember the pose: each slope poses the model on both sides of it."""
        self._pose = (float(flexion), float(deviation))

    def _offset(self, axis, offset):
        f, d = self._pose
        return (f + offset, d) if axis == 0 else (f, d + offset)

    def _slope(self, kind, step, indices):
        """One slope of :data:`SLOPES` (``kind`` 0-3) with half-step ``step``, at the pose."""
        _, quantity, axis = SLOPES[kind]
        ends = []
        for sign in (1, -1):
            self.model.set_pose(*self._offset(axis, sign * step))
            ends.append(np.array([self.model.quantity(quantity, self._columns[i])
                                  for i in indices]))
        return (ends[0] - ends[1]) / (2 * step)

    def quantity(self, kind, index):
        """One slope (m/rad) of muscle ``index`` at the pose of :meth:`set_pose`; ``kind`` 0-3
        with the step h, then each block of four with a step of :data:`CHECK_STEPS`."""
        step = self.step * self._multiples[kind // len(SLOPES)]
        return float(self._slope(kind % len(SLOPES), step, [index])[0])

    def geometry(self, flexion, deviation, cache=True):
        """Every slope of the driven muscles at one pose, shape (4 * 3, len(muscles)),
        m/rad: twelve poses (θ ± h, ± 2h, ± h/10 about each axis), each giving all lengths and
        arms."""
        key = (float(flexion), float(deviation))
        if cache and key in self._cache:
            return self._cache[key].copy()
        self.set_pose(flexion, deviation)
        values = np.empty((len(self.quantity_names), len(self.muscles)))
        for block, multiple in enumerate(self._multiples):
            step = multiple * self.step
            for axis in (0, 1):
                f_up, d_up = self._offset(axis, step)
                f_down, d_down = self._offset(axis, -step)
                upper = self.model.geometry(f_up, d_up, cache=False)
                lower = self.model.geometry(f_down, d_down, cache=False)
                slope = (upper - lower)[:, self._columns] / (2 * step)
                for kind, (_, quantity, slope_axis) in enumerate(SLOPES):
                    if slope_axis == axis:
                        values[kind + block * len(SLOPES)] = slope[quantity]
        self._cache[key] = values
        return values.copy()


@dataclass
class MomentArmSlopes:
    """The geometry's slopes (m/rad) of the 43 muscles at every sample of a trajectory, and
    where they came from.

    ``slopes`` maps each name of :data:`SLOPES` (step h) and the same name plus each suffix
    of :data:`CHECK_STEPS` (the checks' steps) to an (N, 43) array; columns of muscles outside
    :data:`SLOPE_MUSCLES` (the intrinsic hand muscles) are NaN.
    """

    flexion: np.ndarray                  # (N,) rad, the poses' flexion angles
    deviation: np.ndarray                # (N,) rad, the poses' deviation angles
    slopes: dict                         # name -> (N, 43) m/rad
    step_rad: float                      # h of the central differences
    model_path: str
    method: str
    poses: int
    error_estimate: float                # m/rad, largest grid check kept
    seconds: float
    from_cache: bool

    @property
    def dL_flex_dflexion(self) -> np.ndarray:
        """∂L_flex/∂flexion (m/rad), (N, 43)."""
        return self.slopes["dL_flex_dflexion"]

    @property
    def dL_dev_ddeviation(self) -> np.ndarray:
        """∂L_dev/∂deviation (m/rad), (N, 43)."""
        return self.slopes["dL_dev_ddeviation"]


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
    """The slopes of :data:`SLOPES` (m/rad), with the step h and those of :data:`CHECK_STEPS`,
    from OpenSim at every sample.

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
                names = [str(name) for name in stored["names"]]
                return MomentArmSlopes(
                    flexion, deviation, {name: stored[name] for name in names}, step_rad,
                    str(model_path), str(stored["method"]), int(stored["poses"]),
                    float(stored["error_estimate"]), time.perf_counter() - started, True)
    slope_model = SlopeModel(model, step_rad)
    computed, info = checked_trajectory(slope_model, flexion, deviation, method, None,
                                        tolerance, progress)
    values = np.full((flexion.shape[0], len(slope_model.quantity_names), len(model.muscles)),
                     np.nan)
    values[:, :, slope_model._columns] = computed
    slopes = {name: values[:, row] for row, name in enumerate(slope_model.quantity_names)}
    result = MomentArmSlopes(flexion, deviation, slopes, step_rad, str(model_path),
                             info["method"], info["poses"], info.get("error_estimate_m", 0.0),
                             time.perf_counter() - started, False)
    if path is not None:             # an unwritable cache folder: the result, just not kept
        stored = {"names": np.array(list(slopes)), "method": np.array(result.method),
                  "poses": np.array(result.poses),
                  "error_estimate": np.array(result.error_estimate), **slopes}
        keep_in_cache(path, lambda handle: np.savez(handle, **stored))
    return result
