"""The workshop's model, end to end, with the four exercise functions plugged in.

EMG envelopes → activation (Euler) → activations mapped to muscles by name → l̄ → F_FL →
F^M = F0M·a·F_FL → per-muscle and total torques about flexion and deviation → stiffness.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from . import stiffness as stiff
from ._memory import keep_freed_memory
from .emg import representative_emg
from .errors import ExerciseError
from .kinematics import flexion_angle_from_cue
from .model import EXERCISE_SECTIONS
from .muscles import EXTENSOR_GROUP, EXTENSOR_MUSCLES, FLEXOR_GROUP, FLEXOR_MUSCLES

# The model's large arrays reuse freed memory instead of page-faulting fresh pages each run.
keep_freed_memory()

#: Active state of both groups at t = 0 (dimensionless).
INITIAL_ACTIVATION = 0.01
#: Moment arms smaller than this (m) are numerical noise from the model: set to 0.
MOMENT_ARM_FLOOR_M = 1e-15


@dataclass
class Results:
    """Every intermediate of the model for one dataset (N samples, 43 muscles).

    Units: time s; emg, activation, l_norm, force_length dimensionless; muscle_force N;
    torques N·m (+ flexion, + abduction); stiffness_*_analytic and *_short_range N·m/rad;
    stiffness_*_fd in the original's N·m² per unit normalised length (see stiffness.py).
    """

    time: np.ndarray
    muscles: tuple
    emg: np.ndarray                      # (N, 2) flexor, extensor normalised envelopes
    activation: np.ndarray               # (N, 2) active state of each group
    muscle_activation: np.ndarray        # (N, 43) activation of each muscle
    l_norm: np.ndarray                   # (N, 43)
    force_length: np.ndarray             # (N, 43)
    muscle_force: np.ndarray             # (N, 43)
    L_flex: np.ndarray                   # (N, 43) moment arms after the 1e-15 floor
    L_dev: np.ndarray
    torque_flexion_muscles: np.ndarray   # (N, 43)
    torque_deviation_muscles: np.ndarray
    torque_flexion: np.ndarray           # (N,)
    torque_deviation: np.ndarray
    stiffness_flexion_fd: np.ndarray     # (N-1,)
    stiffness_deviation_fd: np.ndarray
    stiffness_flexion_analytic: np.ndarray   # (N,)
    stiffness_deviation_analytic: np.ndarray
    stiffness_flexion_short_range: np.ndarray
    stiffness_deviation_short_range: np.ndarray
    wrist_angle: np.ndarray | None       # (N,) rad, flexion +, or None when no cue
    matlab_compatible: bool = False
    notes: list = field(default_factory=list)
    elapsed_s: float = 0.0

    def muscle(self, name):
        """Column index of a muscle, by name."""
        return self.muscles.index(name)


def _exercise_error(name, problem):
    return ExerciseError(f"{name} (section {EXERCISE_SECTIONS[name]}, "
                         f"workshop_lib/exercises.py): {problem}")


def call_exercise(name, function, *args, expected_shape=None):
    """Call an exercise function; turn its failures into one-line ExerciseErrors.

    A stub's NotImplementedError becomes "not implemented yet: edit ..."; a wrong shape or a
    non-numeric result is named with what was expected.
    """
    try:
        result = function(*args)
    except NotImplementedError:
        raise ExerciseError(f"not implemented yet: edit workshop_lib/exercises.py, "
                            f"function {name} (section {EXERCISE_SECTIONS[name]})") from None
    except ValueError as error:
        if "truth value of an array" in str(error):
            raise _exercise_error(name, "uses `if` on an array: use np.where or arithmetic "
                                        "on whole arrays") from None
        raise _exercise_error(name, f"raised ValueError: {error}") from None
    except Exception as error:
        raise _exercise_error(name, f"raised {type(error).__name__}: {error}") from None
    if result is None:
        raise _exercise_error(name, "returned None: did you forget `return`?")
    try:
        result = np.asarray(result, dtype=np.float64)
    except (TypeError, ValueError):
        raise _exercise_error(name, f"returned {type(result).__name__}, expected numbers") \
            from None
    if expected_shape is not None and result.shape != tuple(expected_shape):
        raise _exercise_error(name, f"returned shape {result.shape}, expected "
                                    f"{tuple(expected_shape)}")
    return result


def integrate_activation(increment, emg, time, initial=INITIAL_ACTIVATION,
                         matlab_compatible=False):
    """Explicit Euler: a[i] = a[i-1] + da(emg[i-1], a[i-1], t[i] - t[i-1]), shape (N, 2).

    By default each group follows the handout's equation on its own. With
    ``matlab_compatible`` the activation branch is taken only when both groups are rising,
    for both at once, as the original MATLAB ``if emg > a`` on 1x2 vectors did; a rising
    group forced onto the deactivation branch gets -da(2a - e, a, dt), which is the plugged-in
    function's own deactivation branch evaluated at the same |e - a|.
    """
    name = "activation_increment"
    emg = np.asarray(emg, dtype=np.float64)
    n = emg.shape[0]
    dt = np.diff(time)
    # One vectorised call first: it checks the shape and catches `if` on arrays, which the
    # per-sample loop below (plain floats, for speed) would not reveal.
    probe_a = np.full((n - 1, 2), 0.5)
    call_exercise(name, increment, emg[:-1], probe_a, dt[:, None],
                  expected_shape=(n - 1, 2))

    # A function that runs in another process (the grader's sandboxed submission) offers
    # ``integrate_euler(emg, dt, initial)``, the same loop run where the function lives: one
    # round trip instead of one per sample.
    integrate_elsewhere = getattr(increment, "integrate_euler", None)
    if integrate_elsewhere is not None and not matlab_compatible:
        try:
            return np.asarray(integrate_elsewhere(emg, dt, float(initial)), dtype=np.float64)
        except Exception as error:
            raise _exercise_error(name, f"raised {type(error).__name__} in the Euler loop: "
                                        f"{error}") from None

    # Flat lists of floats: nested lists would be tracked by the garbage collector.
    e_flexor = emg[:, 0].tolist()
    e_extensor = emg[:, 1].tolist()
    steps = dt.tolist()
    flexor = [0.0] * n
    extensor = [0.0] * n
    x = y = float(initial)
    flexor[0], extensor[0] = x, y
    try:
        for i in range(1, n):
            ef, ee = e_flexor[i - 1], e_extensor[i - 1]
            step = steps[i - 1]
            if matlab_compatible and not (ef > x and ee > y):
                dx = -increment(2 * x - ef, x, step) if ef > x else increment(ef, x, step)
                dy = -increment(2 * y - ee, y, step) if ee > y else increment(ee, y, step)
            else:
                dx = increment(ef, x, step)
                dy = increment(ee, y, step)
            x = x + float(dx)
            y = y + float(dy)
            flexor[i] = x
            extensor[i] = y
    except ExerciseError:
        raise
    except Exception as error:
        raise _exercise_error(name, f"raised {type(error).__name__} on sample {i}: {error}") \
            from None
    return np.column_stack((flexor, extensor))


def map_activations_to_muscles(activation, muscles):
    """N x 43 activations: flexor group → flexors, extensor group → extensors, 0 elsewhere."""
    out = np.zeros((activation.shape[0], len(muscles)))
    for column, name in enumerate(muscles):
        if name in FLEXOR_MUSCLES:
            out[:, column] = activation[:, FLEXOR_GROUP]
        elif name in EXTENSOR_MUSCLES:
            out[:, column] = activation[:, EXTENSOR_GROUP]
    return out


def floor_moment_arms(L):
    """Copy of L with |L| < 1e-15 m set to 0, as the original code did."""
    out = np.array(L, dtype=np.float64, copy=True)
    out[np.abs(out) < MOMENT_ARM_FLOOR_M] = 0.0
    return out


def dataset_geometry(dataset):
    """Data-only inputs of the model, computed once per dataset and cached on it.

    Returns a dict: ``emg`` (N x 2 normalised envelopes), ``L_flex`` and ``L_dev`` (moment
    arms after the 1e-15 m floor), ``wrist_angle`` (rad, or None without a cue), ``driven``
    (columns of the flexors and extensors), their moment arms ``L_flex_driven`` and
    ``L_dev_driven``, and ``dL_flex_dtheta_driven`` (m/rad, or None without a cue).
    """
    cache = dataset.derived
    if "emg" not in cache:
        L_flex = floor_moment_arms(dataset.L_flex)
        L_dev = floor_moment_arms(dataset.L_dev)
        wrist_angle = flexion_angle_from_cue(dataset.labels, dataset.n_samples)
        # Columns of the muscles that receive an EMG activation (flexors and extensors).
        driven = np.array([column for column, name in enumerate(dataset.muscles)
                           if name in FLEXOR_MUSCLES or name in EXTENSOR_MUSCLES])
        dL_flex = (None if wrist_angle is None
                   else stiff.moment_arm_slope(L_flex[:, driven], wrist_angle))
        cache.update(
            emg=representative_emg(dataset), L_flex=L_flex, L_dev=L_dev,
            wrist_angle=wrist_angle, driven=driven, L_flex_driven=L_flex[:, driven],
            L_dev_driven=L_dev[:, driven], dL_flex_dtheta_driven=dL_flex,
        )
    return cache


def simulate(dataset, functions, matlab_compatible=False, emg=None,
             initial_activation=INITIAL_ACTIVATION):
    """Run the whole model on a dataset with the given exercise functions.

    Parameters
    ----------
    dataset : Dataset
    functions : ModelFunctions
        The four exercise functions (student's, solution's or a submission's).
    matlab_compatible : bool
        Reproduce the original MATLAB activation quirk (see :func:`integrate_activation`).
    emg : ndarray, shape (N, 2), optional
        Normalised envelopes to use instead of the dataset's own.
    initial_activation : float
        Active state of both groups at t = 0.

    Returns
    -------
    Results
    """
    started = _time.perf_counter()
    n, m = dataset.n_samples, len(dataset.muscles)
    geometry = dataset_geometry(dataset)
    if emg is None:
        emg = geometry["emg"]
    L_flex, L_dev = geometry["L_flex"], geometry["L_dev"]
    activation = integrate_activation(functions.activation_increment, emg, dataset.time,
                                      initial_activation, matlab_compatible)
    muscle_activation = map_activations_to_muscles(activation, dataset.muscles)
    l_norm = call_exercise("normalized_fibre_length", functions.normalized_fibre_length,
                           dataset.lMT, dataset.lsT, dataset.l0M, expected_shape=(n, m))
    force_length = call_exercise("force_length_factor", functions.force_length_factor,
                                 l_norm, muscle_activation, expected_shape=(n, m))
    muscle_force = dataset.F0M * muscle_activation * force_length
    torque_flexion_muscles = call_exercise("muscle_torques", functions.muscle_torques,
                                           L_flex, muscle_force, expected_shape=(n, m))
    torque_deviation_muscles = call_exercise("muscle_torques", functions.muscle_torques,
                                             L_dev, muscle_force, expected_shape=(n, m))

    stiffness = joint_stiffness_estimates(dataset, geometry, functions, l_norm,
                                          muscle_activation, muscle_force)
    notes = []
    if geometry["wrist_angle"] is None:
        notes.append("no flexion cue in Raw_EMG.mat: the analytic flexion stiffness leaves "
                     "out the geometric term -sum F*dL/dtheta")
    notes.append("the analytic deviation stiffness leaves out the geometric term: the "
                 "deviation angle is not varied in this task")

    results = Results(
        time=dataset.time, muscles=dataset.muscles, emg=emg, activation=activation,
        muscle_activation=muscle_activation, l_norm=l_norm, force_length=force_length,
        muscle_force=muscle_force, L_flex=L_flex, L_dev=L_dev,
        torque_flexion_muscles=torque_flexion_muscles,
        torque_deviation_muscles=torque_deviation_muscles,
        torque_flexion=torque_flexion_muscles.sum(axis=1),
        torque_deviation=torque_deviation_muscles.sum(axis=1),
        wrist_angle=geometry["wrist_angle"], matlab_compatible=matlab_compatible,
        notes=notes, **stiffness,
    )
    results.elapsed_s = _time.perf_counter() - started
    return results


def joint_stiffness_estimates(dataset, geometry, functions, l_norm, muscle_activation,
                              muscle_force):
    """The three joint-stiffness estimates about flexion and deviation (see stiffness.py).

    Only the flexors and extensors are evaluated: the intrinsic muscles get no activation, so
    their F^M and k are 0 in all three estimates and leaving them out changes no sum.
    """
    driven = geometry["driven"]
    a = muscle_activation[:, driven]
    F = muscle_force[:, driven]
    l_bar = l_norm[:, driven]
    l0M = dataset.l0M[driven]
    L_flex = geometry["L_flex_driven"]
    L_dev = geometry["L_dev_driven"]
    dL_flex = geometry["dL_flex_dtheta_driven"]

    fd_muscle = stiff.finite_difference_muscle_stiffness(F, l_bar)
    fl_slope = stiff.force_length_slope(functions.force_length_factor, l_bar, a)
    k_muscle = stiff.analytic_muscle_stiffness(dataset.F0M[driven], l0M, a, fl_slope)
    k_short_range = stiff.short_range_muscle_stiffness(F, l0M)
    return dict(
        stiffness_flexion_fd=stiff.finite_difference_joint_stiffness(L_flex, fd_muscle),
        stiffness_deviation_fd=stiff.finite_difference_joint_stiffness(L_dev, fd_muscle),
        stiffness_flexion_analytic=stiff.joint_stiffness(L_flex, k_muscle, F, dL_flex),
        stiffness_deviation_analytic=stiff.joint_stiffness(L_dev, k_muscle),
        stiffness_flexion_short_range=stiff.joint_stiffness(L_flex, k_short_range),
        stiffness_deviation_short_range=stiff.joint_stiffness(L_dev, k_short_range),
    )
