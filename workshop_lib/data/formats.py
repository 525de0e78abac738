"""The workshop's data formats and constants, in one place: the nine files, their variables,
the armband's channels, the 43 muscles of the wrist model and how the two EMG groups drive
them.

Muscles are always addressed by name: the column order of a dataset comes from its own
Muscle_list.mat, never from these tuples.
"""

#: Muscles driven by the flexor EMG group (armband channels 3-6).
FLEXOR_MUSCLES = (
    "FCR", "FCU", "PL", "FDSL", "FDSR", "FDSM", "FDSI", "FDPL", "FDPR", "FDPM", "FDPI", "FPL",
)
#: Muscles driven by the extensor EMG group (armband channels 1, 2, 8-12).
EXTENSOR_MUSCLES = (
    "ECRL", "ECRB", "ECU", "EDCL", "EDCR", "EDCM", "EDCI", "EDM", "EIP", "EPL", "EPB", "APL",
)
#: Intrinsic hand muscles: no EMG was recorded for them, so they get zero activation.
INTRINSIC_MUSCLES = (
    "1stDI_MC1", "1stDI_MC2", "1stPI", "2ndDI", "2ndPI", "3rdDI", "3rdPI", "4thDI", "ADM",
    "ADPo", "ADPt", "APB", "FDM", "FPB", "LUMI", "LUML", "LUMM", "LUMR", "OPP",
)
#: Every muscle of the model, in the workshop's alphabetical order (Muscle_list.mat).
ALL_MUSCLES = tuple(sorted(FLEXOR_MUSCLES + EXTENSOR_MUSCLES + INTRINSIC_MUSCLES,
                           key=lambda name: name.upper()))

#: Index of each EMG group in the N x 2 envelope and activation arrays.
FLEXOR_GROUP = 0
EXTENSOR_GROUP = 1
GROUP_NAMES = ("flexor", "extensor")


def muscle_group(name):
    """Return 'flexor', 'extensor' or 'intrinsic' for a muscle name."""
    if name in FLEXOR_MUSCLES:
        return "flexor"
    if name in EXTENSOR_MUSCLES:
        return "extensor"
    if name in INTRINSIC_MUSCLES:
        return "intrinsic"
    raise KeyError(f"unknown muscle {name!r}: expected one of the 43 muscles of the wrist model")


#: Environment variable that points the loader at a data folder.
DATA_ENV_VAR = "WORKSHOP_DATA"
#: Default data folder, relative to the current directory.
DEFAULT_DATA_DIR = "Input_data"

N_MUSCLES = len(ALL_MUSCLES)
#: Channels of the armband (columns of every raw EMG array).
N_EMG_CHANNELS = 12
#: Armband channels (0-based) averaged into each group's representative EMG; channel 7
#: (1-based) is unused.
FLEXOR_CHANNELS = (2, 3, 4, 5)
EXTENSOR_CHANNELS = (0, 1, 7, 8, 9, 10, 11)

#: file name -> (variable, description) for the MAT v5 files of the MSK model.
MSK_FILES = {
    "Muscle_list.mat": ("Muscle_list", "1x43 MATLAB string array of muscle names"),
    "Muscle_properties.mat": ("Muscle_properties", "3x43 rows F0M (N), l0M (m), lsT (m)"),
    "time.mat": ("time", "Nx1 time in s"),
    "lMT.mat": ("LMT_lengths", "Nx43 muscle-tendon lengths in m"),
    "L_flex.mat": ("L_flex", "Nx43 moment arms about flexion in m"),
    "L_dev.mat": ("L_dev", "Nx43 moment arms about deviation in m"),
}
#: file name -> description, for the MAT v7.3 EMG recordings (struct RecInfo).
EMG_FILES = {
    "Raw_EMG.mat": "raw EMG of the task",
    "FlexionMVC.mat": "flexion maximal voluntary contraction",
    "ExtensionMVC.mat": "extension maximal voluntary contraction",
}
#: Every file a data folder must hold.
REQUIRED_FILES = tuple(MSK_FILES) + tuple(EMG_FILES)
#: Written by ``msk`` beside the nine files: where they came from, how the EMG is normalised
#: and the angle convention (which the loader reads).
PROVENANCE_FILE = "msk_provenance.json"
