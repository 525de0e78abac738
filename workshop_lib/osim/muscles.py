"""OpenSim's own muscles (Millard2012EquilibriumMuscle) on the workbook's activations.

The wrist model carries a full muscle model for each of its 43 muscles (Millard et al. 2013):
a compliant tendon, a passive fibre force, a force-velocity relation and pennation. Here each
muscle is given an activation, the model is posed (:class:`.geometry.WristModel`:
``flexion``, ``deviation`` and their coupled coordinates) and ``Model.equilibrateMuscles``
finds the fibre length at which fibre and tendon forces balance, with every speed zero (a
static pose: the force-velocity factor is 1). What is read back is the tendon force (N, what
the muscle pulls on the bones with) and its passive-fibre part along the tendon.

Two changes to the model as it is in the file, both said where they are made:

* ``minimum_activation`` is set to 0 (the file has 0.01; Millard's fibre damping, 0.1 here,
  allows 0): the workbook's intrinsic hand muscles get no activation, and "the same
  activations" must mean that;
* the rigid-tendon variant sets ``ignore_tendon_compliance`` on every muscle (a second model
  with its own system: the tendon then stays at its slack length, as in the workbook).

Speed: about 3 ms per pose of all 43 muscles (equilibrium included); ``opensim`` is imported
only when a model is loaded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataError, WorkshopError
from .geometry import DEVIATION_COORDINATE, FLEXION_COORDINATE, WristModel

#: What a user without OpenSim is told.
OPENSIM_MISSING = ("compare-opensim needs OpenSim's Python package 'opensim', which is not "
                   "installed: pip install -r requirements-msk.txt")


class MillardWrist:
    """The wrist model's Millard muscles, posed and equilibrated at given activations.

    Parameters
    ----------
    path : str or Path
        The ``.osim`` wrist model.
    muscles : sequence of str
        The dataset's muscle names, in its column order: the activations and forces follow it.
    rigid_tendon : bool
        Ignore tendon compliance (the tendon keeps its slack length).
    """

    def __init__(self, path, muscles, rigid_tendon=False):
        try:
            import opensim as osim
        except ImportError:
            raise WorkshopError(OPENSIM_MISSING) from None
        self.pose = WristModel(path)
        model = self.pose._model
        muscle_set = model.getMuscles()
        names = {muscle_set.get(i).getName() for i in range(muscle_set.getSize())}
        missing = [name for name in muscles if name not in names]
        if missing:
            raise DataError(f"{path}: the dataset's muscle {missing[0]!r} is not in the model "
                            f"({len(missing)} of {len(muscles)} missing): expected the model "
                            f"that made the dataset's lMT.mat")
        self.muscles = tuple(muscles)
        self._muscles = []
        for name in self.muscles:
            muscle = osim.Millard2012EquilibriumMuscle.safeDownCast(muscle_set.get(name))
            if muscle is None:
                raise DataError(f"{path}: muscle {name!r} is a "
                                f"{muscle_set.get(name).getConcreteClassName()}, expected a "
                                f"Millard2012EquilibriumMuscle")
            muscle.set_minimum_activation(0.0)
            if rigid_tendon:
                muscle.set_ignore_tendon_compliance(True)
            self._muscles.append(muscle)
        self.rigid_tendon = rigid_tendon
        # The properties changed: a new system and state, every coordinate at 0 again.
        self.pose._state = model.initSystem()
        for coordinate in self.pose._coordinates:
            coordinate.setValue(self.pose._state, 0.0, False)
        self._model = model
        coordinates = model.getCoordinateSet()
        #: (min, max) of the two wrist coordinates (rad).
        self.ranges = {name: (coordinates.get(name).getRangeMin(),
                              coordinates.get(name).getRangeMax())
                       for name in (FLEXION_COORDINATE, DEVIATION_COORDINATE)}

    def equilibrium(self, flexion, deviation, activation):
        """Tendon force, its passive-fibre part (N) and lMT (m) of each muscle at one pose.

        Parameters
        ----------
        flexion, deviation : float
            Wrist angles (rad).
        activation : ndarray, shape (n_muscles,)
            Activation of each muscle (0-1), in :attr:`muscles` order.

        Returns
        -------
        ndarray, shape (3, n_muscles)
        """
        self.pose.set_pose(flexion, deviation)
        state = self.pose._state
        for muscle, value in zip(self._muscles, activation):
            muscle.setActivation(state, float(value))
        try:
            self._model.equilibrateMuscles(state)
        except Exception as error:  # noqa: BLE001 - OpenSim raises RuntimeError with long texts
            first = (str(error).strip().splitlines() or ["no details"])[0]
            raise DataError(f"OpenSim could not equilibrate the muscles at flexion "
                            f"{flexion:+.4f} rad, deviation {deviation:+.4f} rad ({first})"
                            ) from None
        self._model.realizeDynamics(state)
        return np.array([[m.getTendonForce(state) for m in self._muscles],
                         [m.getPassiveFiberForceAlongTendon(state) for m in self._muscles],
                         [m.getLength(state) for m in self._muscles]])

    def force_velocity(self, fibre_velocity_m_s):
        """Millard's force-velocity factor of each muscle for fibre velocities (m/s).

        ``fibre_velocity_m_s`` has shape (K, n_muscles), + lengthening; each muscle's velocity
        is normalised by its maximum contraction velocity (l0M per second) times l0M.
        """
        velocity = np.asarray(fibre_velocity_m_s, dtype=np.float64)
        out = np.empty_like(velocity)
        for column, muscle in enumerate(self._muscles):
            curve = muscle.getForceVelocityCurve()
            scale = muscle.getMaxContractionVelocity() * muscle.getOptimalFiberLength()
            out[:, column] = [curve.calcValue(float(v)) for v in velocity[:, column] / scale]
        return out


@dataclass
class MillardForces:
    """Forces (N) of the Millard muscles at K poses, shape (K, n_muscles) each."""

    tendon: np.ndarray
    passive: np.ndarray
    tendon_rigid: np.ndarray
    passive_rigid: np.ndarray
    force_velocity: np.ndarray | None     # factor at the given fibre velocities, or None
    lMT: np.ndarray                        # m, from the model at the poses (a check)
    poses: int


def check_angles(model: MillardWrist, flexion, deviation, time):
    """A one-line DataError when an angle is outside its coordinate's range in the model."""
    for name, angles in ((FLEXION_COORDINATE, flexion), (DEVIATION_COORDINATE, deviation)):
        low, high = model.ranges[name]
        outside = np.flatnonzero((angles < low) | (angles > high))
        if outside.size:
            i = outside[0]
            raise DataError(f"the {name} angle {angles[i]:+.4f} rad at t = {time[i]:.3f} s is "
                            f"outside the model's '{name}' range {low:+.4f} to {high:+.4f} rad "
                            f"({outside.size} samples): pick another --angle")


def millard_forces(path, muscles, flexion, deviation, activation, time,
                   fibre_velocity=None, progress=False):
    """Equilibrate the Millard muscles at every pose, compliant and rigid tendons.

    Parameters
    ----------
    path : str or Path
        The ``.osim`` wrist model.
    muscles : sequence of str
        Column order of ``activation`` (the dataset's muscles).
    flexion, deviation, time : ndarray, shape (K,)
        Wrist angles (rad) and times (s, for messages) of the poses.
    activation : ndarray, shape (K, n_muscles)
    fibre_velocity : ndarray, shape (K, n_muscles), optional
        Fibre velocities (m/s, + lengthening) at which to read Millard's force-velocity factor.
    progress : bool
        Show a progress bar (tqdm).

    Returns
    -------
    MillardForces
    """
    compliant = MillardWrist(path, muscles)
    check_angles(compliant, flexion, deviation, time)
    rigid = MillardWrist(path, muscles, rigid_tendon=True)
    n = len(flexion)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=2 * n, desc="OpenSim equilibrium", unit="pose", leave=False)
    out = np.empty((2, n, 3, len(muscles)))
    for variant, model in enumerate((compliant, rigid)):
        for i in range(n):
            out[variant, i] = model.equilibrium(flexion[i], deviation[i], activation[i])
            if bar is not None:
                bar.update()
    if bar is not None:
        bar.close()
    factor = None if fibre_velocity is None else compliant.force_velocity(fibre_velocity)
    return MillardForces(tendon=out[0, :, 0], passive=out[0, :, 1], tendon_rigid=out[1, :, 0],
                         passive_rigid=out[1, :, 1], force_velocity=factor, lMT=out[0, :, 2],
                         poses=2 * n)
