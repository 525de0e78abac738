"""The pipeline end to end: shapes, physical ranges, conventions, and the MATLAB-compatible
activation against an independent transcription of the original code.

Laws that hold on any subject (shapes, mapping by name, the three stiffness formulas) take the
``dataset``/``results`` fixtures and run on the demo subject when the real data is absent;
the real subject's own numbers take the ``real_*`` fixtures and skip without it.
"""

import numpy as np
import pytest

from workshop_lib import simulate
from workshop_lib.data import formats
from workshop_lib.model.chain import INITIAL_ACTIVATION
from workshop_lib.model.emg import (
    EXTENSOR_CHANNELS,
    FLEXOR_CHANNELS,
    envelope,
    group_envelopes,
    representative_emg,
)
from workshop_lib.model.stiffness import FD_MIN_LENGTH_STEP


def test_shapes_of_every_result(dataset, results):
    n, m = dataset.n_samples, 43
    r = results
    for name in ("emg", "activation"):
        assert getattr(r, name).shape == (n, 2), name
    for name in ("muscle_activation", "l_norm", "force_length", "muscle_force",
                 "torque_flexion_muscles", "torque_deviation_muscles"):
        assert getattr(r, name).shape == (n, m), name
    for name in ("torque_flexion", "torque_deviation", "stiffness_flexion_analytic",
                 "stiffness_deviation_analytic", "stiffness_flexion_short_range",
                 "stiffness_deviation_short_range", "wrist_angle"):
        assert getattr(r, name).shape == (n,), name
    assert r.stiffness_flexion_fd.shape == (n - 1,)
    assert r.stiffness_deviation_fd.shape == (n - 1,)


def test_physical_ranges(real_dataset, real_results):
    r = real_results
    assert np.all(np.isfinite(r.torque_flexion)) and np.all(np.isfinite(r.torque_deviation))
    assert r.activation[0] == pytest.approx([INITIAL_ACTIVATION] * 2)
    assert 0 < r.activation.min() and r.activation.max() < 1
    assert 0.2 < r.l_norm.min() and r.l_norm.max() < 1.7
    assert np.all((0 <= r.force_length) & (r.force_length <= 1))
    assert np.all(r.muscle_force >= 0)
    assert np.all(r.muscle_force <= real_dataset.F0M + 1e-9)
    # The subject flexes harder than he extends: a peak flexion torque of about 13 N·m.
    assert 5 < r.torque_flexion.max() < 25
    assert -10 < r.torque_flexion.min() < 0
    assert np.abs(r.torque_deviation).max() < 10


def test_activations_are_mapped_by_name(dataset, results):
    r = results
    for name in dataset.muscles:
        column = r.muscle_activation[:, dataset.muscle_index(name)]
        group = formats.muscle_group(name)
        if group == "flexor":
            np.testing.assert_array_equal(column, r.activation[:, formats.FLEXOR_GROUP])
        elif group == "extensor":
            np.testing.assert_array_equal(column, r.activation[:, formats.EXTENSOR_GROUP])
        else:
            assert not column.any() and not r.muscle_force[:, dataset.muscle_index(name)].any()


def test_torques_are_moment_arm_times_force_and_sum(results):
    r = results
    np.testing.assert_allclose(r.torque_flexion_muscles, r.L_flex * r.muscle_force)
    np.testing.assert_allclose(r.torque_flexion, r.torque_flexion_muscles.sum(axis=1))
    np.testing.assert_allclose(r.torque_deviation, (r.L_dev * r.muscle_force).sum(axis=1))
    assert np.all((r.L_flex == 0) | (np.abs(r.L_flex) >= 1e-15))


def test_muscle_column_order_comes_from_the_file(real_dataset, solution_functions):
    """Reversing the columns (and the names) must not change any muscle's result."""
    import dataclasses

    order = np.arange(43)[::-1]
    flipped = dataclasses.replace(
        real_dataset, muscles=tuple(real_dataset.muscles[i] for i in order),
        F0M=real_dataset.F0M[order], l0M=real_dataset.l0M[order], lsT=real_dataset.lsT[order],
        lMT=real_dataset.lMT[:, order], L_flex=real_dataset.L_flex[:, order],
        L_dev=real_dataset.L_dev[:, order], derived={})
    a = simulate(real_dataset, solution_functions)
    b = simulate(flipped, solution_functions)
    np.testing.assert_allclose(b.muscle_force, a.muscle_force[:, order])
    np.testing.assert_allclose(b.torque_flexion, a.torque_flexion, rtol=1e-12, atol=1e-12)


def matlab_activation(emg, time, initial=0.01):
    """Independent transcription of the original MATLAB loop and activation_function.m:
    `if emg > a` on the 1x2 row is true only when every element is."""
    a = np.empty_like(emg)
    a[0] = initial
    for i in range(1, emg.shape[0]):
        e, prev, dt = emg[i - 1], a[i - 1], time[i] - time[i - 1]
        if np.all(e > prev):
            tau = 0.010 * (0.5 + 1.5 * prev)
        else:
            tau = 0.040 / (0.5 + 1.5 * prev)
        a[i] = prev + (e - prev) / tau * dt
    return a


def per_group_activation(emg, time, initial=0.01):
    """The handout's per-group equation, written independently of the solution module."""
    a = np.empty_like(emg)
    a[0] = initial
    for i in range(1, emg.shape[0]):
        e, prev, dt = emg[i - 1], a[i - 1], time[i] - time[i - 1]
        tau = np.where(e > prev, 0.010 * (0.5 + 1.5 * prev), 0.040 / (0.5 + 1.5 * prev))
        a[i] = prev + (e - prev) / tau * dt
    return a


def test_default_activation_follows_the_per_group_equation(dataset, results):
    expected = per_group_activation(results.emg, dataset.time)
    np.testing.assert_allclose(results.activation, expected, rtol=1e-12, atol=1e-14)


def test_matlab_compatible_matches_the_original_code_and_differs_where_it_should(
        real_dataset, solution_functions, real_results):
    matlab = simulate(real_dataset, solution_functions, matlab_compatible=True)
    expected = matlab_activation(real_results.emg, real_dataset.time)
    np.testing.assert_allclose(matlab.activation, expected, rtol=1e-12, atol=1e-14)

    # The two agree until the first step where exactly one group rises.
    default = real_results.activation
    rising = real_results.emg[:-1] > default[:-1]
    first_split = int(np.argmax(rising[:, 0] != rising[:, 1]))
    np.testing.assert_array_equal(matlab.activation[: first_split + 1],
                                  default[: first_split + 1])
    assert not np.allclose(matlab.activation, default)
    # The shared README: the quirk changes the flexion torque by up to ~7 % of its peak.
    change = np.abs(matlab.torque_flexion - real_results.torque_flexion).max()
    assert 0.03 < change / np.abs(real_results.torque_flexion).max() < 0.10


def test_wrist_angle_matches_the_motion_file(real_data_dir, real_results):
    motion_file = real_data_dir.parent / "MSK_modelling" / "wrist_motion.csv"
    if not motion_file.is_file():
        pytest.skip(f"{motion_file} not available: cannot verify the angle reconstruction")
    motion = np.loadtxt(motion_file, delimiter=",", skiprows=1)
    np.testing.assert_allclose(real_results.wrist_angle, motion[:, 2], atol=1e-8)


def test_moment_arms_obey_virtual_work(real_dataset, real_results):
    """L_flex = -dlMT/dθ: the sign convention the analytic stiffness relies on.

    Checked per muscle on the median error where the wrist moves. Observed exception: OpenSim's
    FPL moment arm is not the derivative of its length in this model (median error 9 mm), so
    FPL is left out; FDPM's path wraps, which gives isolated spikes (hence the median).
    """
    theta = real_results.wrist_angle
    speed = np.gradient(theta)
    moving = np.abs(speed) > 2e-4                          # rad per sample, away from rest
    dlMT_dtheta = np.gradient(real_dataset.lMT, axis=0)[moving] / speed[moving, None]
    error = np.median(np.abs(-dlMT_dtheta - real_dataset.L_flex[moving]), axis=0)
    scale = np.abs(real_dataset.L_flex).max(axis=0)
    for name, e, s in zip(real_dataset.muscles, error, scale):
        if name != "FPL":
            assert e < 0.02 * s + 1e-6, f"{name}: median |L + dlMT/dθ| = {e:.2e} m"


def test_finite_difference_stiffness_is_the_original_formula(results):
    r = results
    dF = np.diff(r.muscle_force, axis=0)
    dl = np.diff(r.l_norm, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        K = np.where(np.abs(dl) < FD_MIN_LENGTH_STEP, np.nan, dF / dl)
    np.testing.assert_allclose(r.stiffness_flexion_fd, np.nansum(r.L_flex[1:] ** 2 * K, axis=1))
    np.testing.assert_allclose(r.stiffness_deviation_fd, np.nansum(r.L_dev[1:] ** 2 * K, axis=1))


def test_analytic_stiffness_is_the_derivative_of_the_force(dataset, results,
                                                           solution_functions):
    """Σ L²·k with k from the closed-form Gaussian slope, and the geometric term from dL/dθ."""
    r = results
    a, l_bar = r.muscle_activation, r.l_norm
    optimum = 1 + 0.15 * (1 - a)
    slope = -2 * (l_bar - optimum) / 0.45 ** 2 * r.force_length      # ∂F_FL/∂l̄
    k = dataset.F0M * a * slope / dataset.l0M                         # N/m
    np.testing.assert_allclose(r.stiffness_deviation_analytic, (r.L_dev ** 2 * k).sum(axis=1),
                               rtol=1e-6, atol=1e-9)
    # Geometric term: compare the fitted dL/dθ with finite differences where the wrist moves.
    theta = r.wrist_angle
    moving = np.abs(np.gradient(theta)) > 2e-4
    dL = np.gradient(r.L_flex, axis=0)[moving] / np.gradient(theta)[moving, None]
    geometric = -(r.muscle_force[moving] * dL).sum(axis=1)
    expected = (r.L_flex[moving] ** 2 * k[moving]).sum(axis=1) + geometric
    scale = np.abs(expected).max()
    close = np.abs(r.stiffness_flexion_analytic[moving] - expected) < 0.05 * scale
    # Finite differences of L spike where a path wraps (FDPM): allow those few samples.
    assert close.mean() > 0.99


def test_short_range_stiffness(dataset, results):
    r = results
    k = 23 * r.muscle_force / dataset.l0M
    np.testing.assert_allclose(r.stiffness_flexion_short_range, (r.L_flex ** 2 * k).sum(axis=1))
    assert r.stiffness_flexion_short_range.min() >= 0


def test_envelope_of_a_sine_is_its_rectified_mean():
    """A 87.3 Hz sine passes the 10-450 Hz band; its rectified mean is 2A/π."""
    fs, amplitude = 1000.0, 3.0
    t = np.arange(4000) / fs
    raw = amplitude * np.sin(2 * np.pi * 87.3 * t)[:, None] * np.ones((1, 12))
    env = envelope(raw, fs)
    middle = env[1000:3000]
    # 87.3 Hz, not 100 Hz: 10 samples per period would bias the rectified mean by 3 %.
    np.testing.assert_allclose(middle, 2 * amplitude / np.pi, rtol=0.02)


def test_group_envelope_is_the_mean_of_its_channels_envelopes(dataset):
    """group_envelopes low-passes each group's mean once: the same as averaging envelopes."""
    fs = dataset.sampling_rate_hz
    per_channel = envelope(dataset.emg_raw, fs)
    groups = group_envelopes(dataset.emg_raw, fs)
    scale = np.abs(per_channel).max()
    np.testing.assert_allclose(groups[:, formats.FLEXOR_GROUP],
                               per_channel[:, FLEXOR_CHANNELS].mean(axis=1),
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(groups[:, formats.EXTENSOR_GROUP],
                               per_channel[:, EXTENSOR_CHANNELS].mean(axis=1),
                               rtol=0, atol=1e-12 * scale)
    only_flexors = group_envelopes(dataset.emg_raw, fs, groups=(formats.FLEXOR_GROUP,))
    assert np.array_equal(only_flexors[:, formats.FLEXOR_GROUP], groups[:, formats.FLEXOR_GROUP])
    assert np.isnan(only_flexors[:, formats.EXTENSOR_GROUP]).all()


def test_emg_is_normalised_by_the_mvc_peak(real_dataset):
    import dataclasses

    # Using the flexion MVC as the task makes the flexor envelope peak exactly at 1.
    as_task = dataclasses.replace(real_dataset, emg_raw=real_dataset.mvc_flexion_raw, derived={})
    emg = representative_emg(as_task)
    assert emg[:, formats.FLEXOR_GROUP].max() == pytest.approx(1.0)
    task = representative_emg(real_dataset)
    assert 0.2 < task.max() < 1.5 and task.min() > -0.05


@pytest.mark.slow
@pytest.mark.parametrize("setting, expected", [(None, True), ("0", False)])
def test_freed_memory_is_kept_by_the_entry_points_not_at_import(setting, expected, tmp_path):
    """Importing workshop_lib leaves glibc alone; the command line sets its thresholds
    (WORKSHOP_MALLOC_TUNING=0: not)."""
    import os
    import subprocess
    import sys

    from workshop_lib.model.memory import _running_on_glibc

    if not _running_on_glibc():
        pytest.skip("not a glibc system: keep_freed_memory does nothing here")
    env = {k: v for k, v in os.environ.items() if k != "WORKSHOP_MALLOC_TUNING"}
    if setting is not None:
        env["WORKSHOP_MALLOC_TUNING"] = setting
    code = ("import workshop_lib, workshop_lib.model.memory as m, workshop_lib.cli as cli\n"
            "import workshop_lib.teaching.notebook, workshop_lib.checks\n"
            "print(m._applied)\n"
            "cli.main(['run', '--out', 'not-an-output.txt'])\n"
            "print(m._applied)\n")
    completed = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.split() == ["None", str(expected)]
