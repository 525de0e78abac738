"""The OpenSim wrist model posed at the task's angles: muscle-tendon lengths and moment arms.

Speed: one OpenSim pose costs about 1.5 ms for the 43 lengths and 0.33 ms per
``computeMomentArm`` (86 per pose), or about 2 ms for all 86 moment arms with the shared solve
of :mod:`.moment_arms` (checked against ``computeMomentArm``). Rather than every
sample, :func:`trajectory_geometry` evaluates a grid of angles (step ``grid_step_rad``) and its
midpoints, interpolates each quantity with cubic splines, and checks the interpolation at every
midpoint. Where the check misses ``tolerance_m``, that interval is refined for the quantities
that missed: local grids of 8, then 16 sub-intervals, checked the same way; where even the
finest check misses (the model's wrapping surfaces make some lengths and moment arms jump at a
few angles), that muscle's quantity is computed with OpenSim at every sample angle of the
interval instead. The grid's nodes and refined intervals are shared among worker processes and
its nodes are cached on disk (:mod:`.grid`). ``opensim`` is imported only here, when a
model is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..data.formats import ALL_MUSCLES
from ..errors import DataError, WorkshopError
from .grid import (  # noqa: F401 - the grid's constants, also read from here
    DEFAULT_TOLERANCE_M,
    GRID_STEPS_RAD,
    MIN_GRID_INTERVALS,
    REFINE_LEVELS,
    REFINE_TOLERANCE_FACTOR,
    _progress_bar,
    grid_geometry,
)

#: What to tell a user whose environment has no OpenSim.
OPENSIM_MISSING = ("the msk step needs OpenSim's Python package 'opensim', which is not "
                   "installed: pip install -r requirements-msk.txt")
#: The model's coordinates that the cue drives.
FLEXION_COORDINATE = "flexion"
DEVIATION_COORDINATE = "deviation"
#: How the geometry is computed: the checked grid, each distinct angle, or every sample.
METHODS = ("grid", "distinct", "per-sample")


def opensim_installed() -> bool:
    """True when OpenSim's Python package can be imported (found, not imported: 1 s)."""
    from importlib.util import find_spec

    return find_spec("opensim") is not None


def import_opensim():
    """Import and return the ``opensim`` module, or raise a one-line WorkshopError."""
    try:
        import opensim
    except ImportError:
        raise WorkshopError(OPENSIM_MISSING) from None
    return opensim


# ---------------------------------------------------------------------------------------------
# The OpenSim model

class WristModel:
    """The OpenSim wrist model, posed by its ``flexion`` and ``deviation`` coordinates.

    Parameters
    ----------
    path : str or Path
        An ``.osim`` model with the 43 muscles of the workshop (by name) and coordinates
        ``flexion`` and ``deviation`` (rad).
    """

    def __init__(self, path):
        path = Path(path)
        if not path.is_file():
            raise DataError(f"{path}: model file not found (expected an OpenSim .osim wrist "
                            f"model, e.g. ../shared/MSK_modelling/Wrist_Model.osim)")
        osim = import_opensim()
        # The model names .vtp bone meshes that only a viewer needs: their absence is a
        # warning per file, so only errors are shown.
        osim.Logger.setLevelString("error")
        try:
            model = osim.Model(str(path))
            state = model.initSystem()
        except Exception as error:  # noqa: BLE001 - OpenSim raises RuntimeError/IOError with long texts
            first = (str(error).strip().splitlines() or ["no details"])[0]
            raise DataError(f"{path}: not a readable OpenSim model ({first})") from None
        self.path = path
        self._osim, self._model, self._state = osim, model, state
        muscle_set = model.getMuscles()
        by_name = {muscle_set.get(i).getName(): muscle_set.get(i)
                   for i in range(muscle_set.getSize())}
        missing = [name for name in ALL_MUSCLES if name not in by_name]
        if missing:
            raise DataError(f"{path}: the model has no muscle named {missing[0]!r} "
                            f"({len(missing)} of the workshop's 43 missing), expected the "
                            f"43 muscles of the wrist model")
        self.muscles = ALL_MUSCLES
        self._muscles = [by_name[name] for name in ALL_MUSCLES]
        #: The rows of :meth:`geometry` (and the ``kind`` of :meth:`quantity`), all in m.
        self.quantity_names = ("lMT", "L_flex", "L_dev")
        self.unit = "m"
        coordinates = model.getCoordinateSet()
        for name in (FLEXION_COORDINATE, DEVIATION_COORDINATE):
            if not coordinates.contains(name):
                raise DataError(f"{path}: the model has no coordinate {name!r}, expected "
                                f"wrist coordinates 'flexion' and 'deviation' (rad)")
        self._coordinates = [coordinates.get(i) for i in range(coordinates.getSize())]
        self._flexion = coordinates.get(FLEXION_COORDINATE)
        self._deviation = coordinates.get(DEVIATION_COORDINATE)
        self._couplers, self._needs_assembly = self._read_constraints(coordinates)
        for coordinate in self._coordinates:
            coordinate.setValue(state, 0.0, False)
        self._pose = (0.0, 0.0)
        #: Full poses already computed, (flexion, deviation) -> (3, 43) array: recordings of
        #: the same task share their grid nodes, so a second one costs far less.
        self.geometry_cache = {}
        self._arms = None          # PoseMomentArms, made (and checked) when first needed

    def _read_constraints(self, coordinates):
        """Single-input coordinate couplers (applied directly); anything else: assemble."""
        osim, constraints = self._osim, self._model.getConstraintSet()
        couplers, needs_assembly = [], False
        for i in range(constraints.getSize()):
            constraint = constraints.get(i)
            if not constraint.isEnforced(self._state):
                continue
            coupler = osim.CoordinateCouplerConstraint.safeDownCast(constraint)
            names = coupler.getIndependentCoordinateNames() if coupler else None
            if coupler is None or names is None or names.getSize() != 1:
                needs_assembly = True
                continue
            couplers.append((coordinates.get(names.get(0)),
                             coordinates.get(coupler.getDependentCoordinateName()),
                             coupler.getFunction()))
        return couplers, needs_assembly

    def cache_identity(self):
        """What the grid cache keys this model's poses by: the model file (its bytes) and the
        OpenSim version that computes them."""
        return [self.path], [f"opensim {self._osim.GetVersion()}", " ".join(self.quantity_names)]

    @property
    def properties(self):
        """F0M (N), l0M (m), lsT (m), each shape (43,), in :attr:`muscles` order."""
        return (np.array([m.getMaxIsometricForce() for m in self._muscles]),
                np.array([m.getOptimalFiberLength() for m in self._muscles]),
                np.array([m.getTendonSlackLength() for m in self._muscles]))

    def set_pose(self, flexion, deviation):
        """Pose the model: the two wrist angles (rad), coupled coordinates from their couplers."""
        state, vector = self._state, self._osim.Vector
        self._pose = (flexion, deviation)
        self._deviation.setValue(state, float(deviation), False)
        self._flexion.setValue(state, float(flexion), False)
        for independent, dependent, function in self._couplers:
            dependent.setValue(state, function.calcValue(vector(1, independent.getValue(state))),
                               False)
        if self._needs_assembly:
            self._model.assemble(state)
        self._model.realizePosition(state)
        if self._arms is not None:
            self._arms.new_pose()

    def moment_arms(self):
        """The :class:`.moment_arms.PoseMomentArms` of this model (flexion, deviation),
        checked against ``computeMomentArm`` the first time (at a few poses; the model is
        posed back where it was)."""
        if self._arms is None:
            from .moment_arms import PoseMomentArms

            arms = PoseMomentArms(self, (self._flexion, self._deviation))
            pose = self._pose
            arms.check()
            self._arms = arms
            self.set_pose(*pose)
        return self._arms

    def prepare(self):
        """What every pose needs, made before worker processes are forked (the moment arms'
        check)."""
        self.moment_arms()

    def quantity(self, kind, index):
        """One quantity of the current pose: 0 lMT, 1 L_flex, 2 L_dev (m) of muscle ``index``."""
        if kind == 0:
            return self._muscles[index].getLength(self._state)
        return float(self.moment_arms().of_muscles([index])[kind - 1, 0])

    def quantities(self, columns):
        """:meth:`quantity` of several ``columns`` (kind * 43 + muscle) at the current pose,
        in one pass: each muscle's moment arms come from one solve."""
        n = len(self._muscles)
        columns = np.asarray(columns)
        kinds, muscles = columns // n, columns % n
        out = np.empty(columns.size)
        lengths = np.flatnonzero(kinds == 0)
        out[lengths] = [self._muscles[i].getLength(self._state) for i in muscles[lengths]]
        arms = np.flatnonzero(kinds > 0)
        if arms.size:
            wanted = np.unique(muscles[arms])
            values = self.moment_arms().of_muscles(wanted)
            out[arms] = values[kinds[arms] - 1, np.searchsorted(wanted, muscles[arms])]
        return out

    def geometry(self, flexion, deviation, cache=True):
        """lMT, L_flex, L_dev (m) of the 43 muscles at one pose, shape (3, 43).

        With ``cache`` a pose computed before is returned from memory.
        """
        key = (float(flexion), float(deviation))
        cached = self.geometry_cache.get(key) if cache else None
        if cached is not None:
            return cached.copy()
        arms = self.moment_arms()
        self.set_pose(flexion, deviation)
        state = self._state
        values = np.vstack([[m.getLength(state) for m in self._muscles],
                            arms.of_muscles(range(len(self._muscles)))])
        self.geometry_cache[key] = values
        return values.copy()


# ---------------------------------------------------------------------------------------------
# Geometry along a trajectory

@dataclass
class Geometry:
    """Muscle geometry along a trajectory (N samples x 43 muscles), and how it was computed."""

    lMT: np.ndarray
    L_flex: np.ndarray
    L_dev: np.ndarray
    method: str
    poses: int                       # full OpenSim poses evaluated (all 43 muscles)
    direct_values: int = 0           # single quantities computed at sample angles (grid)
    refined_values: int = 0          # single quantities computed at refinement nodes (grid)
    error_estimate_m: float = 0.0    # grid: largest midpoint check error kept (m)
    notes: list = field(default_factory=list)
    grid_nodes: str = ""             # grid: where the nodes came from ("485 computed", ...)
    workers: int = 1                 # grid: processes that shared it


def trajectory_geometry(model, flexion, deviation, method="grid",
                        grid_step_rad=None, tolerance_m=DEFAULT_TOLERANCE_M,
                        progress=False, workers=None, cache=True):
    """lMT, L_flex and L_dev for every sample of a wrist trajectory.

    Parameters
    ----------
    model : WristModel
    flexion, deviation : ndarray, shape (N,)
        Wrist angles (rad).
    method : {'grid', 'distinct', 'per-sample'}
        'per-sample' poses the model at every sample (the reference); 'distinct' at each
        distinct pair of angles (exact, same values); 'grid' (default) interpolates a grid
        along the one angle that varies and checks it (module docstring); with both angles
        varying it falls back to 'distinct'.
    grid_step_rad, tolerance_m : float
        Grid step (rad; default from :data:`GRID_STEPS_RAD`) and the largest interpolation
        error (m) accepted before a quantity is computed directly in that grid interval.
    progress : bool
        Show a progress bar (tqdm).
    workers : int, optional
        Processes that share the grid (default: one per core; 1 computes in this one).
    cache : bool
        Read the grid's nodes from the cache folder and keep them there
        (:mod:`.grid`; ``WORKSHOP_CACHE=0`` turns it off too).

    Returns
    -------
    Geometry
    """
    values, info = checked_trajectory(model, flexion, deviation, method, grid_step_rad,
                                      tolerance_m, progress, workers, cache)
    return Geometry(values[:, 0], values[:, 1], values[:, 2], **info)


def checked_trajectory(model, flexion, deviation, method="grid", grid_step_rad=None,
                       tolerance=DEFAULT_TOLERANCE_M, progress=False, workers=None,
                       cache=True):
    """Every quantity of ``model`` at every sample of a wrist trajectory, shape (N, K, 43).

    ``model`` is a :class:`WristModel` or anything with its interface: ``muscles``,
    ``quantity_names`` (K of them), ``geometry(flexion, deviation, cache)`` -> (K, 43),
    ``set_pose(flexion, deviation)`` and ``quantity(kind, index)`` at that pose (the moment
    arms' derivatives of :mod:`.slopes` use the same grid). ``method`` and the rest
    as in :func:`trajectory_geometry`; ``tolerance`` is in the quantities' unit. The grid's
    disk cache is used by a model that has ``cache_identity()`` -> (files, extra strings), its
    memory of computed poses by one with a ``geometry_cache`` dict. Returns
    (values, info) with info the keyword arguments of :class:`Geometry` but the arrays.
    """
    if method not in METHODS:
        raise WorkshopError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    flexion = np.asarray(flexion, dtype=np.float64)
    deviation = np.asarray(deviation, dtype=np.float64)
    varying = [angles for angles in (flexion, deviation) if np.ptp(angles) > 0]
    if method == "grid" and len(varying) == 1:
        return grid_geometry(model, flexion, deviation, grid_step_rad, tolerance, progress,
                             workers, cache)
    if method == "per-sample":
        poses, inverse = np.column_stack([flexion, deviation]), np.arange(flexion.shape[0])
    else:
        poses, inverse = np.unique(np.column_stack([flexion, deviation]), axis=0,
                                   return_inverse=True)
        inverse = inverse.reshape(-1)
        method = "distinct"
    bar = _progress_bar(progress, len(poses), f"OpenSim ({method})")
    values = np.empty((len(poses), len(model.quantity_names), len(model.muscles)))
    for i, (f, d) in enumerate(poses):
        values[i] = model.geometry(f, d, cache=method != "per-sample")
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    return values[inverse], dict(method=method, poses=len(poses))
