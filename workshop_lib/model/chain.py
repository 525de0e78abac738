"""The workshop's model, stage by stage, with the four exercise functions plugged in: the
one place where the chain is written.

EMG envelopes → activation (Euler) → activations mapped to muscles by name → l̄ → F_FL →
F^M = F0M·a·F_FL → per-muscle and total torques about flexion and deviation → stiffness.

Everything that runs the model (the notebooks, the instant checks' reference, the explorers,
the grader's references and the command line) calls :func:`simulate`, with ``until`` to stop
after a stage; no other module multiplies F0M by anything (:func:`muscle_forces` is stage 4
for a caller that already holds a and F_FL).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..data.dataset import Dataset
from ..data.formats import EXTENSOR_GROUP, EXTENSOR_MUSCLES, FLEXOR_GROUP, FLEXOR_MUSCLES
from ..data.kinematics import apply_convention
from ..errors import WorkshopError
from . import stiffness as stiff
from .functions import ExerciseFunctions, call_exercise, exercise_error
from .signal_cache import emg_and_cue_angle
from .student_code import describe_exception, unprotected

#: Active state of both groups at t = 0 (dimensionless).
INITIAL_ACTIVATION = 0.01
#: Moment arms smaller than this (m) are numerical noise from the model: set to 0.
MOMENT_ARM_FLOOR_M = 1e-15
#: The stages of the chain, in order; ``simulate(..., until=stage)`` stops after one.
#: "fibre_length" needs exercise 2 alone; every later stage also needs the activation.
STAGES = ("activation", "fibre_length", "force_length", "force", "torque", "stiffness")


@dataclass
class Results:
    """Every intermediate of the model for one dataset (N samples, 43 muscles).

    Stages after ``until`` are None ("fibre_length" alone also leaves the activation None).
    Units: time s; emg, activation, l_norm, force_length dimensionless; muscle_force N;
    torques N·m (+ flexion / − extension; + ulnar deviation (adduction) / − radial deviation
    (abduction), the sign of the model's ``deviation`` coordinate: a + deviation shortens
    ECU and FCU); stiffness_*_analytic and *_short_range N·m/rad; stiffness_*_fd in the
    original's N·m² per unit normalised length (see stiffness.py). ``stiffness_geometry``
    says where the analytic estimates' dL/dθ came from: "fit" (a polynomial fit of L along
    the flexion angle; the deviation estimate is then the active part Σ L²·k only) or
    "opensim" (the model's slopes, :func:`use_moment_arm_slopes`; the analytic estimates then
    use the chain-rule form and flag the samples where the paths are not smooth).
    """

    time: np.ndarray
    muscles: tuple
    emg: np.ndarray                      # (N, 2) flexor, extensor normalised envelopes
    L_flex: np.ndarray                   # (N, 43) moment arms after the 1e-15 floor
    L_dev: np.ndarray
    wrist_angle: np.ndarray | None       # (N,) rad, flexion +, or None when no cue
    until: str = "stiffness"
    stiffness_geometry: str = "fit"
    activation: np.ndarray | None = None           # (N, 2) active state of each group
    muscle_activation: np.ndarray | None = None    # (N, 43) activation of each muscle
    l_norm: np.ndarray | None = None               # (N, 43)
    force_length: np.ndarray | None = None         # (N, 43)
    muscle_force: np.ndarray | None = None         # (N, 43)
    torque_flexion_muscles: np.ndarray | None = None   # (N, 43)
    torque_deviation_muscles: np.ndarray | None = None
    torque_flexion: np.ndarray | None = None       # (N,)
    torque_deviation: np.ndarray | None = None
    stiffness_flexion_fd: np.ndarray | None = None     # (N-1,)
    stiffness_deviation_fd: np.ndarray | None = None
    stiffness_flexion_analytic: np.ndarray | None = None   # (N,)
    stiffness_deviation_analytic: np.ndarray | None = None
    stiffness_flexion_short_range: np.ndarray | None = None
    stiffness_deviation_short_range: np.ndarray | None = None
    #: (N,) bool with OpenSim's slopes: True where the muscle paths are not smooth at the
    #: sample (the analytic K from two steps disagree); None without them.
    stiffness_flexion_flagged: np.ndarray | None = None
    stiffness_deviation_flagged: np.ndarray | None = None
    matlab_compatible: bool = False
    notes: list = field(default_factory=list)
    elapsed_s: float = 0.0

    def muscle(self, name: str) -> int:
        """Column index of a muscle, by name."""
        return self.muscles.index(name)

    def computed(self, name: str) -> np.ndarray:
        """The array ``name`` of a stage the chain ran (a later stage's is None: asking for
        it is the caller's bug, said in one line)."""
        value = getattr(self, name)
        if value is None:
            raise ValueError(f"Results.{name} was not computed (simulate(..., until="
                             f"{self.until!r}))")
        return value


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
        except Exception as error:  # noqa: BLE001  (student code may raise anything)
            problem, _ = describe_exception(increment, error)
            raise exercise_error(name, f"{problem} (in the Euler loop)") from None

    # Plain floats cannot be changed in place: the loop calls the function without the
    # copying wrapper of student_code.protected (16 000 calls).
    increment = unprotected(increment)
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
    except WorkshopError:
        raise
    except Exception as error:  # noqa: BLE001  (student code may raise anything)
        problem, _ = describe_exception(increment, error)
        raise exercise_error(name, f"{problem} (on sample {i} of the Euler loop)") from None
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
        # The angle behind the dataset's geometry: the cue, under msk's --angle convention.
        emg, cue_angle = emg_and_cue_angle(dataset)
        wrist_angle = apply_convention(cue_angle, dataset.angle_convention)
        # Columns of the muscles that receive an EMG activation (flexors and extensors).
        driven = np.array([column for column, name in enumerate(dataset.muscles)
                           if name in FLEXOR_MUSCLES or name in EXTENSOR_MUSCLES])
        dL_flex = (None if wrist_angle is None
                   else stiff.moment_arm_slope(L_flex[:, driven], wrist_angle))
        cache.update(
            emg=emg, L_flex=L_flex, L_dev=L_dev,
            wrist_angle=wrist_angle, driven=driven, L_flex_driven=L_flex[:, driven],
            L_dev_driven=L_dev[:, driven], dL_flex_dtheta_driven=dL_flex,
        )
    return cache


#: How far the fit-based analytic stiffness is from the model's own -dT/dθ (OpenSim posed at
#: θ ± 1e-4 rad on every 40th sample at fixed activation, workshop's data, solution
#: functions; tests/test_science.py measures both): flexion, % of max |K|; deviation, the
#: range (N·m/rad) of the geometric term that the fit cannot give.
FIT_FLEXION_ERROR_PERCENT = 23
FIT_DEVIATION_GEOMETRIC_RANGE = (-13.9, 5.1)


def wrist_pose(dataset: Dataset):
    """The wrist angles (rad) behind the dataset's geometry: (flexion, deviation), each (N,).

    Flexion from the cue (``wrist_angle``), deviation 0 (the workshop's task); None without
    a flexion cue.
    """
    angle = dataset_geometry(dataset)["wrist_angle"]
    return None if angle is None else (angle, np.zeros_like(angle))


def use_moment_arm_slopes(dataset: Dataset, slopes: dict, source: str) -> None:
    """Make every later :func:`simulate` on ``dataset`` use OpenSim's slopes (m/rad).

    Parameters
    ----------
    dataset : Dataset
    slopes : dict
        Name -> (N, 43) array, the names of ``workshop_lib.osim.slopes.SLOPES`` with the
        step h and the same with each check's suffix (``_2h``, ``_tenth_h``: ``CHECK_STEPS``;
        e.g. ``moment_arm_slopes(...).slopes``): every
        sample's dl^MT/dθ and dL/dθ about flexion and deviation. NaN is allowed for muscles
        no EMG group drives (their F^M is 0).
    source : str
        Where they came from, for the run's notes (e.g. the .osim file).

    The slopes live in the dataset's derived cache, beside the fit they replace, so the
    notebooks' ``run`` and the command line take them through the one chain.
    """
    geometry = dataset_geometry(dataset)
    driven = geometry["driven"]
    kept = {}
    expected = (dataset.n_samples, len(dataset.muscles))
    for name, value in slopes.items():
        value = np.asarray(value, dtype=np.float64)
        if value.shape != expected:
            raise WorkshopError(f"{name}: shape {value.shape}, expected {expected} "
                                f"(samples x muscles of {dataset.source or 'the dataset'})")
        if not np.all(np.isfinite(value[:, driven])):
            raise WorkshopError(f"{name}: non-finite values for muscles an EMG group drives, "
                                f"expected finite m/rad")
        kept[name] = value[:, driven]
    geometry["exact_slopes"] = dict(kept, source=str(source))


def muscle_forces(F0M: np.ndarray, muscle_activation: np.ndarray,
                  force_length: np.ndarray) -> np.ndarray:
    """Stage 4, F^M = F0M·a·F_FL (N), shape (N, 43): the chain's own product, also for
    callers that hold a and F_FL already (the checks' inputs to exercise 5)."""
    return F0M * muscle_activation * force_length


def _needs(until: str, stage: str) -> bool:
    """True when the chain must compute ``stage`` to reach ``until``."""
    if stage == "activation":
        return until != "fibre_length"
    return STAGES.index(until) >= STAGES.index(stage)


def _unchanged(_name: str, value: np.ndarray) -> np.ndarray:
    return value


def simulate(dataset: Dataset, functions: ExerciseFunctions, until: str = "stiffness", *,
             matlab_compatible: bool = False, emg: np.ndarray | None = None,
             initial_activation: float = INITIAL_ACTIVATION,
             activation: np.ndarray | None = None,
             after_exercise: Callable[[str, np.ndarray], np.ndarray] | None = None,
             ) -> Results:
    """Run the model on a dataset with the given exercise functions, up to a stage.

    Parameters
    ----------
    dataset : Dataset
    functions : ModelFunctions or StudentModel
        The four exercise functions (student's, solution's or a submission's).
    until : str
        The last stage to compute, one of :data:`STAGES` (default: all of them). A section
        needs only the exercises before its stage: "fibre_length" needs exercise 2 alone.
    matlab_compatible : bool
        Reproduce the original MATLAB activation quirk (see :func:`integrate_activation`).
    emg : ndarray, shape (N, 2), optional
        Normalised envelopes to use instead of the dataset's own.
    initial_activation : float
        Active state of both groups at t = 0.
    activation : ndarray, shape (N, 2), optional
        The groups' activation, already integrated: skips the Euler loop (an explorer that
        changes only the force-length curve).
    after_exercise : callable(name, array) -> array, optional
        Applied to each exercise's output before the next stage uses it (the checks'
        reference rounds there, see ``workshop_lib.checks.reference``).

    Returns
    -------
    Results
        With the stages after ``until`` left None.
    """
    if until not in STAGES:
        raise ValueError(f"until={until!r}: expected one of {', '.join(STAGES)}")
    started = _time.perf_counter()
    n, m = dataset.n_samples, len(dataset.muscles)
    geometry = dataset_geometry(dataset)
    keep = after_exercise or _unchanged
    results = Results(time=dataset.time, muscles=dataset.muscles,
                      emg=geometry["emg"] if emg is None else emg,
                      L_flex=geometry["L_flex"], L_dev=geometry["L_dev"],
                      wrist_angle=geometry["wrist_angle"], until=until,
                      matlab_compatible=matlab_compatible)
    if _needs(until, "activation"):
        if activation is None:
            activation = integrate_activation(functions.activation_increment, results.emg,
                                              dataset.time, initial_activation,
                                              matlab_compatible)
        results.activation = activation
        results.muscle_activation = map_activations_to_muscles(activation, dataset.muscles)
    if _needs(until, "fibre_length"):
        results.l_norm = keep("normalized_fibre_length", call_exercise(
            "normalized_fibre_length", functions.normalized_fibre_length, dataset.lMT,
            dataset.lsT, dataset.l0M, expected_shape=(n, m)))
    if _needs(until, "force_length"):
        results.force_length = keep("force_length_factor", call_exercise(
            "force_length_factor", functions.force_length_factor, results.l_norm,
            results.muscle_activation, expected_shape=(n, m)))
    if _needs(until, "force"):
        results.muscle_force = muscle_forces(dataset.F0M,
                                             results.computed("muscle_activation"),
                                             results.computed("force_length"))
    if _needs(until, "torque"):
        for axis, arms in (("flexion", results.L_flex), ("deviation", results.L_dev)):
            per_muscle = keep("muscle_torques", call_exercise(
                "muscle_torques", functions.muscle_torques, arms, results.muscle_force,
                expected_shape=(n, m)))
            setattr(results, f"torque_{axis}_muscles", per_muscle)
            setattr(results, f"torque_{axis}", per_muscle.sum(axis=1))
    if _needs(until, "stiffness"):
        for name, value in joint_stiffness_estimates(dataset, geometry, functions,
                                                     results).items():
            setattr(results, name, value)
        results.notes.extend(stiffness_notes(geometry))
        if "exact_slopes" in geometry:
            results.stiffness_geometry = "opensim"
    results.elapsed_s = _time.perf_counter() - started
    return results


def stiffness_notes(geometry: dict) -> list:
    """What the analytic stiffness estimates include, and how far off they are, in words."""
    exact = geometry.get("exact_slopes")
    if exact is not None:
        return [f"analytic stiffness from the slopes of lMT and L of {exact['source']} "
                f"about flexion and deviation, chain-rule form sum(-dlMT/dtheta)*L*k - "
                f"sum F*dL/dtheta: equal to OpenSim's own -dT/dtheta within "
                f"{stiff.OPENSIM_AGREEMENT_PERCENT:g} % of the {stiff.ROBUST_PEAK_PERCENTILE}th-"
                f"percentile |K| where the muscle paths are smooth; the samples where they "
                f"are not are flagged"]
    low, high = FIT_DEVIATION_GEOMETRIC_RANGE
    notes = []
    if geometry["wrist_angle"] is None:
        notes.append("no flexion cue in Raw_EMG.mat: the analytic flexion stiffness leaves "
                     "out the geometric term -sum F*dL/dtheta")
    else:
        notes.append(f"analytic flexion stiffness: dL/dtheta from a degree-"
                     f"{stiff.MOMENT_ARM_FIT_DEGREE} fit of L(theta), off the model's own "
                     f"-dT/dtheta by up to {FIT_FLEXION_ERROR_PERCENT} % of max |K| on the "
                     f"workshop's data; --osim MODEL.osim takes it from OpenSim")
    notes.append(f"analytic deviation stiffness: the active part sum L^2*k only; its "
                 f"geometric term -sum F*dL_dev/dtheta_dev ({low:+.1f} to {high:+.1f} N*m/rad "
                 f"on the workshop's data) needs the model's derivative about deviation: "
                 f"--osim MODEL.osim")
    return notes


def driven_muscle_stiffness(dataset: Dataset, functions: ExerciseFunctions,
                            results: Results) -> np.ndarray:
    """k = ∂F^M/∂l^M (N/m) of the EMG-driven muscles at fixed activation, shape (N, 24),
    from the model's own force-length function (columns: ``dataset_geometry``'s ``driven``).
    The analytic stiffness estimates and notebook 06's decomposition both start here."""
    driven = dataset_geometry(dataset)["driven"]
    a = results.computed("muscle_activation")[:, driven]
    slope = stiff.force_length_slope(functions.force_length_factor,
                                     results.computed("l_norm")[:, driven], a)
    return stiff.analytic_muscle_stiffness(dataset.F0M[driven], dataset.l0M[driven], a, slope)


def joint_stiffness_estimates(dataset: Dataset, geometry: dict, functions: ExerciseFunctions,
                              results: Results) -> dict:
    """The three joint-stiffness estimates about flexion and deviation (see stiffness.py).

    Only the flexors and extensors are evaluated: the intrinsic muscles get no activation, so
    their F^M and k are 0 in all three estimates and leaving them out changes no sum.
    """
    driven = geometry["driven"]
    F = results.computed("muscle_force")[:, driven]
    l_bar = results.computed("l_norm")[:, driven]
    l0M = dataset.l0M[driven]
    L_flex = geometry["L_flex_driven"]
    L_dev = geometry["L_dev_driven"]
    exact = geometry.get("exact_slopes")

    fd_muscle = stiff.finite_difference_muscle_stiffness(F, l_bar)
    k_muscle = driven_muscle_stiffness(dataset, functions, results)
    k_short_range = stiff.short_range_muscle_stiffness(F, l0M)
    estimates = dict(
        stiffness_flexion_fd=stiff.finite_difference_joint_stiffness(L_flex, fd_muscle),
        stiffness_deviation_fd=stiff.finite_difference_joint_stiffness(L_dev, fd_muscle),
        stiffness_flexion_short_range=stiff.joint_stiffness(L_flex, k_short_range),
        stiffness_deviation_short_range=stiff.joint_stiffness(L_dev, k_short_range),
    )
    if exact is None:
        # Without the model's derivative about deviation the deviation estimate stays the
        # active part (the data hold no deviation angle to fit L_dev against).
        estimates.update(
            stiffness_flexion_analytic=stiff.joint_stiffness(
                L_flex, k_muscle, F, geometry["dL_flex_dtheta_driven"]),
            stiffness_deviation_analytic=stiff.joint_stiffness(L_dev, k_muscle))
        return estimates
    for axis, L in (("flexion", L_flex), ("deviation", L_dev)):
        K, flagged = stiff.opensim_joint_stiffness(L, k_muscle, F, exact, axis)
        estimates[f"stiffness_{axis}_analytic"] = K
        estimates[f"stiffness_{axis}_flagged"] = flagged
    return estimates
