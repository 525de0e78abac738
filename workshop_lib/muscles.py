"""The 43 muscles of the wrist model and how the two EMG groups drive them.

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
