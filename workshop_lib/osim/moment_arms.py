"""OpenSim's moment arms of all 43 muscles at one pose, in one pass instead of 86 solver calls.

``Muscle.computeMomentArm(state, coordinate)`` runs OpenSim's ``MomentArmSolver`` once per
muscle and coordinate: it copies the state, realizes it to velocities, projects a unit speed of
the coordinate onto the constraints (the *coupling vector* C: how every mobility moves with the
coordinate, e.g. ``wrist_hand_r3`` follows ``flexion`` at half its rate), applies a unit tension
along the path (``addInEquivalentForces``), maps the body forces to mobility forces with the
transposed system Jacobian and returns C·f. About 0.33 ms a call, 29 ms per pose: three
quarters of the time of ``msk`` before issue 16.

:class:`PoseMomentArms` does the same arithmetic with the same OpenSim calls, but shares what
is the same for every muscle at a pose: the state is the model's own, already realized to
positions, and C is computed once per coordinate from the model's coordinate couplers (C = 1 at
the coordinate, f'(q) at a coordinate coupled to it by the coupler function f, chained through
couplers of couplers). Each muscle then costs one ``addInEquivalentForces`` and one Jacobian
product, giving both moment arms (flexion and deviation) at once: about 1.8 ms per pose for all
86, against 29 ms.

It is used only where it is checked to be OpenSim's own result. :meth:`PoseMomentArms.check`
compares it with ``computeMomentArm`` for every muscle and both coordinates at a few poses
(:data:`CHECK_POSES`); a muscle whose moment arm differs by more than
:data:`CHECK_TOLERANCE_M` anywhere keeps ``computeMomentArm``. A model whose constraints are not
all single-input coordinate couplers (one that needs assembling) keeps it for every muscle.
"""

from __future__ import annotations

import numpy as np

#: Poses (flexion, deviation, rad) at which the shared solve is compared with
#: ``computeMomentArm``: the rest pose, both directions of flexion, and two mixed with deviation.
CHECK_POSES = ((0.0, 0.0), (0.7, 0.0), (-0.9, 0.0), (0.4, -0.08), (-0.5, 0.12))
#: Largest difference (m) accepted between the shared solve and ``computeMomentArm``. Measured
#: on the wrist model: 3e-17 m at every pose tried (both are the same sums in another order).
CHECK_TOLERANCE_M = 1e-12


class PoseMomentArms:
    """Moment arms about the wrist's coordinates at the pose of a :class:`WristModel`.

    ``wrist`` is the :class:`.geometry.WristModel`; call :meth:`new_pose` whenever its
    pose changes (its ``set_pose`` does). ``coordinates`` are the OpenSim coordinates whose
    moment arms are asked for, in the order of the rows :meth:`of_muscles` returns.
    """

    def __init__(self, wrist, coordinates):
        osim = wrist._osim
        self._osim, self._wrist = osim, wrist
        self._state, self._model = wrist._state, wrist._model
        self._matter = wrist._model.getMatterSubsystem()
        self._coordinates = list(coordinates)
        self._n_speeds = self._state.getNU()
        self._n_bodies = self._model.getBodySet().getSize() + 1       # and ground
        self._zero_force = osim.SpatialVec(osim.Vec3(0.0), osim.Vec3(0.0))
        self._path_forces = osim.Vector(self._n_speeds, 0.0)
        self._generalized = osim.Vector(self._n_speeds, 0.0)
        self._speed_index = {c.getName(): self._speed_of(c) for c in wrist._coordinates}
        self._paths = [muscle.getGeometryPath() for muscle in wrist._muscles]
        # simbody's own StdVectorInt: ``osim.StdVectorInt`` is moco's, whose wrapper finds no
        # destructor when a worker process exits (a "memory leak" line on stderr).
        self._first_derivative = osim.simbody.StdVectorInt([0])
        #: Muscles (indices) whose moment arms come from ``computeMomentArm`` after
        #: :meth:`check`; every muscle until it has run, and always when the model needs
        #: assembling (its coupling is not known from the couplers alone).
        self.solver_muscles = set(range(len(self._paths)))
        self.new_pose()

    def _speed_of(self, coordinate):
        """The index in the state's speeds U of a coordinate's speed."""
        osim = self._osim
        scratch = osim.State(self._state)
        scratch.setU(osim.Vector(self._n_speeds, 0.0))
        coordinate.setSpeedValue(scratch, 1.0)
        return int(np.flatnonzero(scratch.getU().to_numpy())[0])

    def new_pose(self):
        """Forget what was computed at the previous pose."""
        self._coupling = None
        self._forces = {}

    def _couplings(self):
        """C of each coordinate at the current pose, shape (n_coordinates, n_speeds)."""
        if self._coupling is None:
            osim, state = self._osim, self._state
            # Each coupler's rate d(dependent)/d(independent) at the pose: f'(q).
            links = [(self._speed_index[independent.getName()],
                      self._speed_index[dependent.getName()],
                      function.calcDerivative(self._first_derivative,
                                              osim.Vector(1, independent.getValue(state))))
                     for independent, dependent, function in self._wrist._couplers]
            rows = np.zeros((len(self._coordinates), self._n_speeds))
            for row, coordinate in zip(rows, self._coordinates):
                row[self._speed_index[coordinate.getName()]] = 1.0
                # Couplers of couplers: each pass follows one more link of a chain.
                for _ in range(len(links)):
                    for independent, dependent, slope in links:
                        row[dependent] = slope * row[independent]
            self._coupling = rows
        return self._coupling

    def _mobility_forces(self, index):
        """The mobility forces f of a unit tension along muscle ``index``'s path, (n_speeds,)."""
        forces = self._forces.get(index)
        if forces is None:
            osim = self._osim
            body_forces = osim.VectorOfSpatialVec(self._n_bodies, self._zero_force)
            path_forces, generalized = self._path_forces, self._generalized
            path_forces.setToZero()
            self._paths[index].addInEquivalentForces(self._state, 1.0, body_forces, path_forces)
            self._matter.multiplyBySystemJacobianTranspose(self._state, body_forces, generalized)
            forces = generalized.to_numpy() + path_forces.to_numpy()
            self._forces[index] = forces
        return forces

    def of_muscles(self, indices):
        """Moment arms (m) of the muscles ``indices`` about each coordinate, shape
        (n_coordinates, len(indices)); the model must be realized to positions at the pose."""
        indices = list(indices)
        out = np.empty((len(self._coordinates), len(indices)))
        shared = [j for j, index in enumerate(indices) if index not in self.solver_muscles]
        if shared:
            forces = np.array([self._mobility_forces(indices[j]) for j in shared])
            out[:, shared] = self._couplings() @ forces.T
        for j, index in enumerate(indices):
            if index in self.solver_muscles:
                muscle = self._wrist._muscles[index]
                out[:, j] = [muscle.computeMomentArm(self._state, coordinate)
                             for coordinate in self._coordinates]
        return out

    def check(self, poses=CHECK_POSES, tolerance_m=CHECK_TOLERANCE_M):
        """Compare the shared solve with ``computeMomentArm`` at ``poses``, for every muscle
        and coordinate; keep ``computeMomentArm`` for each muscle that differs by more than
        ``tolerance_m`` (m). Returns the largest difference of each muscle, shape (43,)."""
        n = len(self._paths)
        largest = np.zeros(n)
        if self._wrist._needs_assembly:
            self.solver_muscles = set(range(n))
            return np.full(n, np.inf)
        self.solver_muscles = set()
        for flexion, deviation in poses:
            self._wrist.set_pose(flexion, deviation)
            self.new_pose()
            shared = self.of_muscles(range(n))
            solver = np.array([[muscle.computeMomentArm(self._state, coordinate)
                                for muscle in self._wrist._muscles]
                               for coordinate in self._coordinates])
            largest = np.maximum(largest, np.abs(shared - solver).max(axis=0))
        self.solver_muscles = {i for i in range(n) if not largest[i] <= tolerance_m}
        return largest
