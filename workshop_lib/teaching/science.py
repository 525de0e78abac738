"""What the notebooks show about the model's science: the angle is the cue, moment arms by
group, L = -dlMT/dθ as a data check, the stiffness's terms and the muscle-tendon series
stiffness. Each function prints a few checked numbers or draws one figure.
"""

from __future__ import annotations

import numpy as np

from ..data.formats import EXTENSOR_MUSCLES, FLEXOR_MUSCLES, muscle_group
from ..model import stiffness as stiff
from ..model.chain import dataset_geometry, driven_muscle_stiffness, muscle_forces
from ..model.cue_check import cue_emg_agreement
from .plots import new_figure

#: Every 40th sample: where the notebooks count signs and terms (206 of 8240 samples).
EVERY = 40


def _cue_angle_and_emg(dataset):
    """(time s, θ from the cue rad, (N, 2) envelopes): data only, no exercise needed."""
    geometry = dataset_geometry(dataset)
    return dataset.time, geometry["wrist_angle"], geometry["emg"]


def cue_and_emg(dataset):
    """Figure: the cue-derived θ over the task against the two groups' EMG envelopes."""
    time, theta, emg = _cue_angle_and_emg(dataset)
    agreement = cue_emg_agreement(theta, emg, dataset.angle_convention)
    figure, axes = new_figure(2, 1, sharex=True, height=2.8)
    top, bottom = axes[0, 0], axes[1, 0]
    top.plot(time, theta, color="k")
    top.axhline(0, color="k", lw=0.5)
    top.set_ylabel("θ from the cue (rad, + flexion)")
    top.set_title(f"The wrist angle is the cue scaled to ±1.2 rad ({dataset.angle_convention} "
                  f"convention): nothing measured it")
    bottom.plot(time, emg[:, 0], color="tab:blue", label="flexor EMG")
    bottom.plot(time, emg[:, 1], color="tab:red", label="extensor EMG")
    bottom.set_ylabel("normalised envelope (–)")
    bottom.set_xlabel("time (s)")
    if agreement.agrees:
        verdict = "…and the flexors work where θ says flexion"
    elif agreement.disagrees:
        verdict = "…and it runs opposite to the EMG: extensors work where θ says flexion"
    else:
        verdict = "…and the EMG does not tell its sign"
    bottom.set_title(f"{verdict} (corr(θ, e_flex − e_ext) = {agreement.correlation:+.2f})")
    bottom.legend(fontsize=8)
    return figure


def print_cue_agreement(dataset):
    """Does the dataset's angle convention agree with the two groups' EMG (data only)?"""
    _, theta, emg = _cue_angle_and_emg(dataset)
    print(cue_emg_agreement(theta, emg, dataset.angle_convention).line())


def print_peak_flexion_angle(results):
    """Where in the cue's angle the model's largest flexion torque falls."""
    peak = int(np.argmax(results.torque_flexion))
    print(f"largest flexion torque {results.torque_flexion[peak]:.1f} N·m at theta = "
          f"{results.wrist_angle[peak]:+.2f} rad")


def print_moment_arm_signs(results, muscles=("APL", "EPB", "ECU", "FPL")):
    """Share of samples with L_flex > 0, and its range, for muscles whose sign surprises."""
    for name in muscles:
        L = results.L_flex[:, results.muscle(name)]
        print(f"{name} ({muscle_group(name)} EMG): L_flex > 0 on {100 * np.mean(L > 0):.0f} % "
              f"of samples, {1e3 * L.min():+.1f} to {1e3 * L.max():+.1f} mm")


def print_moment_arm_check(dataset, results, spacing_rad=2e-3):
    """L_flex against -dlMT/dθ from the data (distinct angles ≥ 2 mrad apart, sorted)."""
    theta = results.wrist_angle
    order = np.argsort(theta, kind="stable")
    kept = [order[0]]
    for i in order[1:]:
        if theta[i] - theta[kept[-1]] >= spacing_rad:
            kept.append(i)
    keep = np.array(kept)
    derivative = -np.gradient(dataset.lMT[keep], theta[keep], axis=0)
    gap = np.abs(results.L_flex[keep] - derivative)
    driven = dataset_geometry(dataset)["driven"]
    print(f"median |L_flex + dlMT/dtheta| over the 24 driven muscles: "
          f"{np.median(gap[:, driven]):.1e} m")
    for name in ("FPL", "ECU"):
        column = gap[:, dataset.muscle_index(name)]
        print(f"{name}: up to {1e3 * column.max():.1f} mm at theta = "
              f"{theta[keep][np.argmax(column)]:+.2f} rad")
    fpl = dataset.muscle_index("FPL")
    negative = results.L_flex[:, fpl] < 0
    print(f"FPL: -dlMT/dtheta {1e3 * derivative[:, fpl].min():+.1f} to "
          f"{1e3 * derivative[:, fpl].max():+.1f} mm (a flexor throughout); OpenSim's L_flex "
          f"< 0 on {100 * negative.mean():.0f} % of samples"
          + (f" (theta {theta[negative].min():+.2f} to {theta[negative].max():+.2f} rad) is "
             f"its path's artefact" if negative.any() else ""))
    # The cost of the moment arm used, at the flexion torque's peak.
    peak = int(np.argmax(results.torque_flexion))
    virtual_work = float(np.interp(theta[peak], theta[keep], derivative[:, fpl]))
    used = float(results.L_flex[peak, fpl])
    missing = float(results.muscle_force[peak, fpl]) * (virtual_work - used)
    print(f"at the flexion torque's peak (theta = {theta[peak]:+.2f} rad): FPL's L_flex (OpenSim's "
          f"computeMomentArm, what the files hold) {1e3 * used:+.1f} mm, -dlMT/dtheta "
          f"{1e3 * virtual_work:+.1f} mm: with the latter T would be {missing:+.2f} N·m "
          f"({100 * missing / results.torque_flexion[peak]:+.0f} % of T there)")


def print_extension_balance(results):
    """The most extending net flexion torque, and at the extensor EMG's peak the sums of the
    extensor-group and the flexor-group muscles' torques that make the net one, with the
    two groups' activations there."""
    T = results.torque_flexion
    low, peak = int(np.argmin(T)), int(np.argmax(results.emg[:, 1]))
    per_group = {group: float(sum(results.torque_flexion_muscles[peak, i]
                                  for i, name in enumerate(results.muscles)
                                  if muscle_group(name) == group))
                 for group in ("extensor", "flexor")}
    print(f"most extending net torque {T[low]:+.2f} N·m (t = {results.time[low]:.3f} s, "
          f"theta = {results.wrist_angle[low]:+.2f} rad)")
    print(f"at the extensor EMG's peak (t = {results.time[peak]:.3f} s, theta = "
          f"{results.wrist_angle[peak]:+.2f} rad): net {T[peak]:+.2f} = extensor group "
          f"{per_group['extensor']:+.2f} + flexor group {per_group['flexor']:+.2f} N·m, with "
          f"activations {results.activation[peak, 1]:.2f} (extensors) and "
          f"{results.activation[peak, 0]:.2f} (flexors)")


def print_l_norm_ranges(results, muscles=("FCU", "PL", "FPL", "EDCL")):
    for name in muscles:
        values = results.l_norm[:, results.muscle(name)]
        print(f"{name}: l_norm {values.min():.2f} to {values.max():.2f}")


def print_intrinsic_moment_arms(dataset):
    """The intrinsic hand muscles' wrist moment arms in the files (before the 1e-15 floor)."""
    intrinsic = [i for i, name in enumerate(dataset.muscles) if muscle_group(name) == "intrinsic"]
    print(f"{len(intrinsic)} intrinsic muscles: largest |L_flex| "
          f"{np.abs(dataset.L_flex[:, intrinsic]).max():.1e} m, largest |L_dev| "
          f"{np.abs(dataset.L_dev[:, intrinsic]).max():.1e} m")


def print_capacity(dataset, functions):
    """The model's torque at a = 1 at θ = 0 (first sample), per group: F0M is generic."""
    sample = 0
    a = np.ones(len(dataset.muscles))
    l_bar = functions.normalized_fibre_length(dataset.lMT[sample], dataset.lsT, dataset.l0M)
    F = muscle_forces(dataset.F0M, a, functions.force_length_factor(l_bar, a))
    T = dataset.L_flex[sample] * F
    for label, group in (("flexor", FLEXOR_MUSCLES), ("extensor", EXTENSOR_MUSCLES)):
        columns = [dataset.muscle_index(name) for name in group]
        print(f"{label} group at a = 1, theta = 0: {T[columns].sum():+.1f} N·m")


def stiffness_terms(dataset, results, functions, dL_dtheta, L=None, dlMT_dtheta=None):
    """Per sample: the active term and the geometric term −Σ F·dL/dθ (N·m/rad), and the
    short-range stiffness in series with the tendon plus the geometric term.

    The active term is Σ (−dl^MT/dθ)·L·k, the chain-rule form ``run --osim`` uses, when
    ``dlMT_dtheta`` (m/rad, the driven muscles' columns) is given, else Σ L²·k (equal where
    L = −dl^MT/dθ, which FPL's OpenSim moment arm is not).
    """
    driven = dataset_geometry(dataset)["driven"]
    L = results.L_flex if L is None else L
    L, F = L[:, driven], results.muscle_force[:, driven]
    lever = L if dlMT_dtheta is None else -np.asarray(dlMT_dtheta)
    k = driven_muscle_stiffness(dataset, functions, results)
    active = np.sum(lever * L * k, axis=1)
    geometric = -np.sum(F * dL_dtheta, axis=1)
    k_short = stiff.short_range_muscle_stiffness(F, dataset.l0M[driven])
    k_tendon = stiff.tendon_stiffness(F, dataset.F0M[driven], dataset.lsT[driven])
    with np.errstate(invalid="ignore", divide="ignore"):
        k_series = np.where(k_short > 0, k_short * k_tendon / (k_short + k_tendon), 0.0)
    series = np.sum(lever * L * k_series, axis=1) + geometric
    return active, geometric, series


def print_negative_stiffness(active, geometric):
    """Where the flexion estimate is negative (every 40th sample), which term makes it so."""
    points = np.arange(0, active.shape[0], EVERY)
    K = active[points] + geometric[points]
    negative = K < 0
    dominated = negative & (geometric[points] < 0) & (np.abs(geometric[points])
                                                     > np.abs(active[points]))
    print(f"{negative.sum()} of {points.size} sampled points have K < 0; at "
          f"{dominated.sum()} of them the geometric term is negative and larger than the "
          f"active term; the active term is negative at {np.sum(active[points] < 0)} points")


#: The flexion angle (rad) beyond which a sample counts as flexed or extended, for the
#: stiffness's regions: half the cue's 1.2 rad plateau.
REGION_ANGLE_RAD = 0.6


def print_stiffness_by_region(results, active, geometric):
    """Median K and its two terms (N·m/rad) where the wrist is flexed, near neutral and
    extended (every 40th sample), and which term is the larger there; then K at the peak of
    the flexor EMG."""
    points = np.arange(0, active.shape[0], EVERY)
    theta = results.wrist_angle[points]
    terms = active[points], geometric[points]
    for label, where in ((f"flexed (theta > +{REGION_ANGLE_RAD})", theta > REGION_ANGLE_RAD),
                         (f"neutral (|theta| <= {REGION_ANGLE_RAD})",
                          np.abs(theta) <= REGION_ANGLE_RAD),
                         (f"extended (theta < -{REGION_ANGLE_RAD})",
                          theta < -REGION_ANGLE_RAD)):
        a, g = (term[where] for term in terms)
        share = 100 * np.mean(np.abs(g) > np.abs(a))
        print(f"{label}: {where.sum()} points, median K {np.median(a + g):+.2f} = active "
              f"{np.median(a):+.2f} + geometric {np.median(g):+.2f} N·m/rad; geometric term "
              f"the larger at {share:.0f} %")
    peak = int(np.argmax(results.emg[:, 0]))
    print(f"at the flexor EMG's peak (t = {results.time[peak]:.3f} s, theta = "
          f"{results.wrist_angle[peak]:+.2f} rad): K = {active[peak] + geometric[peak]:+.1f} = "
          f"active {active[peak]:+.1f} + geometric {geometric[peak]:+.1f} N·m/rad")


def print_deviation_geometric_term(dataset, results, slopes):
    """The geometric term about deviation, -Σ F^M·dL_dev/dθ (N·m/rad, OpenSim's slopes), that
    the estimate without OpenSim leaves out: its range, and at the flexor EMG's peak beside
    the active part that estimate keeps (``results`` run without the slopes)."""
    driven = dataset_geometry(dataset)["driven"]
    geometric = -np.sum(results.muscle_force[:, driven]
                        * slopes.dL_dev_ddeviation[:, driven], axis=1)
    active = results.stiffness_deviation_analytic
    K = active + geometric
    peak = int(np.argmax(results.emg[:, 0]))
    print(f"about deviation, the geometric term -sum F dL/dtheta is {geometric.min():+.1f} to "
          f"{geometric.max():+.1f} N·m/rad; at the flexor EMG's peak it is "
          f"{geometric[peak]:+.1f} ({100 * abs(geometric[peak]) / np.max(np.abs(K)):.0f} % of "
          f"max |K|) beside the active part {active[peak]:+.1f} that the estimate without "
          f"OpenSim keeps")


def negative_stiffness_title(results, active, geometric):
    """A title that says where the flexion K (active + geometric) is below 0 in this run:
    the share of the sampled points, of those near neutral, and the median K there."""
    points = np.arange(0, active.shape[0], EVERY)
    K = (active + geometric)[points]
    neutral = np.abs(results.wrist_angle[points]) <= REGION_ANGLE_RAD
    negative = K < 0
    if not negative.any():
        return "K stays above 0 at every sampled point"
    return (f"K < 0 at {100 * negative.mean():.0f} % of the sampled points "
            f"({100 * negative[neutral].mean():.0f} % of those near neutral, median "
            f"{np.median(K[negative]):+.2f} N·m/rad where negative)")


#: The percentile of an MVC's envelope taken as its level (robust to a single spike).
MVC_LEVEL_PERCENTILE = 95


def print_channel_mvc_ratios(dataset):
    """Per EMG channel, the flexion MVC's envelope level over the extension MVC's (95th
    percentiles), beside the group the workshop assigns it to; then the channels whose
    ratio says the other group (a flexor channel under 1, an extensor one over 1)."""
    from ..data.formats import EXTENSOR_CHANNELS, FLEXOR_CHANNELS
    from ..model.emg import envelope

    fs = dataset.sampling_rate_hz
    ratio = (np.percentile(envelope(dataset.mvc_flexion_raw, fs), MVC_LEVEL_PERCENTILE, axis=0)
             / np.percentile(envelope(dataset.mvc_extension_raw, fs), MVC_LEVEL_PERCENTILE,
                             axis=0))
    group = {c: "flexor" for c in FLEXOR_CHANNELS} | {c: "extensor" for c in EXTENSOR_CHANNELS}
    print("flexion/extension MVC envelope ratio per channel (workshop's group): " + ", ".join(
        f"{c + 1}: {ratio[c]:.2f} ({group.get(c, 'unused')})" for c in range(ratio.size)))
    odd = [c + 1 for c in range(ratio.size)
           if (group.get(c) == "flexor" and ratio[c] < 1)
           or (group.get(c) == "extensor" and ratio[c] > 1)]
    print(f"channels whose MVCs say the other group: {', '.join(map(str, odd)) or 'none'}")


def print_conventions(results_by_convention, datasets_by_convention):
    """One line per angle convention of one recording: who defines it, what the EMG says,
    and where the largest flexion torque falls."""
    from ..data.kinematics import DESCRIPTIONS
    from ..model.cue_check import convention_check

    for convention, results in results_by_convention.items():
        agreement = convention_check(datasets_by_convention[convention])
        if agreement is None:
            emg = "the EMG cannot tell (theta constant)"
        else:
            verdict = ("agrees" if agreement.agrees else
                       "disagrees" if agreement.disagrees else "undecided")
            emg = f"corr(theta, e_flex - e_ext) = {agreement.correlation:+.2f}: {verdict}"
        peak = int(np.argmax(results.torque_flexion))
        print(f"{convention}: {DESCRIPTIONS[convention]}; {emg}; largest flexion torque "
              f"{results.torque_flexion[peak]:.1f} N·m at theta = "
              f"{results.wrist_angle[peak]:+.2f} rad")


def print_recordings_agreement(datasets_by_name):
    """For each built recording with a flexion cue: does its convention agree with its EMG?"""
    from ..model.cue_check import convention_check

    for name, dataset in datasets_by_name.items():
        agreement = convention_check(dataset)
        if agreement is not None:
            print(f"{name}: {dataset.angle_convention} convention, corr(theta, e_flex - e_ext) "
                  f"= {agreement.correlation:+.2f}")


def print_deviation_restoring(results_by_name, datasets_by_name):
    """For each deviation trial: corr(deviation torque, posed deviation angle), and in its
    ulnar phase (the angle above half its maximum) the mean torque and the two muscles with
    the largest radial (-) torque there, with their normalised fibre length."""
    from ..data.kinematics import wrist_angles

    for name, dataset in datasets_by_name.items():
        results = results_by_name[name]
        _, theta = wrist_angles(dataset.labels, dataset.n_samples, "deviation",
                                angle=dataset.angle_convention)
        T = results.torque_deviation
        ulnar = theta > 0.5 * theta.max()
        mean = results.torque_deviation_muscles[ulnar].mean(axis=0)
        stretch = results.l_norm[ulnar].mean(axis=0)
        leaders = ", ".join(f"{results.muscles[i]} {mean[i]:+.2f} N·m (l_norm {stretch[i]:.2f})"
                            for i in np.argsort(mean)[:2])
        print(f"{name}: corr(T_dev, theta_dev) = {np.corrcoef(T, theta)[0, 1]:+.2f}; ulnar phase "
              f"(theta_dev > {0.5 * theta.max():.2f} rad): mean T_dev {T[ulnar].mean():+.2f} "
              f"N·m, most radial {leaders}")


def print_sign_lesson(results_by_convention):
    """What the angle's sign changes, one line per convention (same EMG, same model): where
    the largest flexion torque falls and how stretched the flexors are there, and the share
    of samples with a negative analytic flexion stiffness (every 40th sample)."""
    points = slice(None, None, EVERY)
    for convention, results in results_by_convention.items():
        peak = int(np.argmax(results.torque_flexion))
        stretch = ", ".join(f"{name} {results.l_norm[peak, results.muscle(name)]:.2f}"
                            for name in ("FCR", "PL"))
        K = results.stiffness_flexion_analytic[points]
        print(f"{convention}: largest flexion torque {results.torque_flexion[peak]:.1f} N·m "
              f"at theta = {results.wrist_angle[peak]:+.2f} rad (l_norm {stretch}); "
              f"analytic K < 0 at {100 * np.mean(K < 0):.0f} % of samples, median "
              f"{np.median(K):+.2f} N·m/rad")
