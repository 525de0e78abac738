"""The ARMS wrist model's muscle geometry without OpenSim: every muscle's lMT, L_flex and L_dev
along the two paths a recording poses the wrist on (flexion over the model's whole range at
deviation 0; deviation over its whole range at flexion 0), fitted once from
``Wrist_Model.osim`` with OpenSim and shipped as ``wrist_geometry.npz`` beside this module,
evaluated here with numpy alone (so in Pyodide too).

The model is the ARMS hand and wrist model (McFarland DC, Binder-Markey BI, Nichols JA,
Wohlman SJ, de Bruin M, Murray WM, "A Musculoskeletal Model of the Hand and Wrist Capable of
Simulating Functional Tasks", bioRxiv 2021, doi:10.1101/2021.12.28.474357), BSD-3-Clause
for non-commercial use; its copyright notice ships beside the data
(``WRIST_MODEL_LICENSE.txt``) and inside the file.

The quantities are those ``msk`` writes (:mod:`workshop_lib.osim.geometry`): ``getLength``
and OpenSim's moment arm about ``flexion`` and ``deviation`` (its ``computeMomentArm``, the
generalised force of a unit tension, not -dlMT/dθ: they differ where a path point moves with
a coupled coordinate, e.g. FPL), every coupled coordinate set from its coupler. Each path is
a table of OpenSim's values at nodes refined until linear interpolation between them passes a
check at every interval's midpoint (:mod:`workshop_lib.osim.surrogate_fit`); the model's
wrapping surfaces make some moment arms jump (FPL's L_flex by 3 mm near -0.148 rad), and
there the nodes close in on the jump. Mixed poses (both angles nonzero) are not in the file:
off those paths OpenSim's own wrapping fails in places (ECRL's lMT jumps by 0.21 m at flexion
< -1.0 rad with ulnar deviation > 0.2 rad), and no recording poses there.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from ..errors import DataError

#: The fitted surrogate, inside the package (pyproject.toml's package-data ships it).
GEOMETRY_FILE = Path(__file__).with_name("wrist_geometry.npz")
#: The model's copyright and licence notice, shipped beside the data derived from it.
LICENSE_FILE = Path(__file__).with_name("WRIST_MODEL_LICENSE.txt")
#: The quantities of each pose, in the order of :meth:`WristGeometry.evaluate`'s axis 1 (m).
QUANTITIES = ("lMT", "L_flex", "L_dev")
#: The citation every use of the model owes (the model's own notice asks for it).
CITATION = ("McFarland DC, Binder-Markey BI, Nichols JA, Wohlman SJ, de Bruin M, Murray WM. "
            "A Musculoskeletal Model of the Hand and Wrist Capable of Simulating Functional "
            "Tasks. bioRxiv 2021, doi:10.1101/2021.12.28.474357")
#: The two paths of the file: the angle that varies (the other held at 0).
PATHS = ("flexion", "deviation")


class WristGeometry:
    """The fitted geometry of one model: :meth:`evaluate` poses it.

    Attributes
    ----------
    muscles : tuple of str
        The 43 muscles, in the order of the last axis of :meth:`evaluate`.
    ranges : dict
        Each path's angle range (rad, + flexion, + ulnar): the model's coordinate range.
    """

    def __init__(self, path: Path = GEOMETRY_FILE) -> None:
        try:
            with np.load(path, allow_pickle=False) as stored:
                arrays = {name: stored[name] for name in stored.files}
            self.muscles = tuple(str(name) for name in arrays["muscles"])
            self.nodes = {name: arrays[f"{name}_nodes"].astype(np.float64) for name in PATHS}
            self.values = {name: arrays[f"{name}_values"] for name in PATHS}  # (n, 3, 43)
            self.notice = str(arrays["notice"])
            #: F0M (N), l0M (m), lsT (m) of :attr:`muscles`, the model's own (msk writes them).
            self.properties = tuple(arrays[name].astype(np.float64)
                                    for name in ("F0M", "l0M", "lsT"))
        except (OSError, ValueError, KeyError) as error:
            raise DataError(f"{path}: not a readable wrist geometry file ({error}); "
                            f"reinstall the workbook") from None
        self.path = Path(path)
        self.ranges = {name: (float(nodes[0]), float(nodes[-1]))
                       for name, nodes in self.nodes.items()}
        self.metadata = {name: arrays[name] for name in arrays
                         if name.startswith(("model_", "opensim_", "check_"))}

    def along(self, path: str, angles) -> np.ndarray:
        """lMT, L_flex, L_dev (m) of the 43 muscles at ``angles`` (rad) of one path
        (:data:`PATHS`), shape (P, 3, 43): linear between the path's nodes.

        Raises
        ------
        DataError
            An angle outside the model's range (the fit says nothing there).
        """
        angles = np.asarray(angles, dtype=np.float64).reshape(-1)
        nodes, values = self.nodes[path], self.values[path]
        low, high = self.ranges[path]
        outside = (angles < low - 1e-9) | (angles > high + 1e-9) | ~np.isfinite(angles)
        if outside.any():
            bad = float(angles[np.flatnonzero(outside)[0]])
            raise DataError(f"{path} angle {bad:+.4f} rad is outside the wrist model's range "
                            f"{low:+.4f} to {high:+.4f} rad (expected angles the model "
                            f"allows)")
        right = np.clip(np.searchsorted(nodes, angles, side="right"), 1, nodes.size - 1)
        weight = (angles - nodes[right - 1]) / (nodes[right] - nodes[right - 1])
        weight = weight[:, None, None]
        return (1.0 - weight) * values[right - 1] + weight * values[right]

    def evaluate(self, flexion, deviation) -> np.ndarray:
        """lMT, L_flex, L_dev (m) of the 43 muscles at each pose, shape (P, 3, 43).

        Parameters
        ----------
        flexion, deviation : array_like, shape (P,)
            The model's angles (rad): + flexion, + ulnar deviation; at each pose one of them
            is 0 (a recording's paths, module docstring).

        Raises
        ------
        DataError
            A pose with both angles nonzero, or an angle outside the model's range.
        """
        flexion = np.asarray(flexion, dtype=np.float64).reshape(-1)
        deviation = np.asarray(deviation, dtype=np.float64).reshape(-1)
        mixed = (flexion != 0) & (deviation != 0)
        if mixed.any():
            i = int(np.flatnonzero(mixed)[0])
            raise DataError(f"pose {i} has flexion {flexion[i]:+.4f} and deviation "
                            f"{deviation[i]:+.4f} rad: the shipped wrist geometry covers "
                            f"one angle at a time (expected one of them 0; msk poses mixed "
                            f"poses with OpenSim)")
        out = self.along("flexion", flexion)
        on_deviation = deviation != 0
        if on_deviation.any():
            out[on_deviation] = self.along("deviation", deviation[on_deviation])
        return out

    def columns(self, muscles) -> np.ndarray:
        """Indices into :attr:`muscles` of ``muscles`` (a dataset's column order).

        Raises
        ------
        DataError
            A muscle the model has not.
        """
        index = {name: i for i, name in enumerate(self.muscles)}
        missing = [name for name in muscles if name not in index]
        if missing:
            raise DataError(f"{self.path}: the wrist model has no muscle named "
                            f"{missing[0]!r}, expected the 43 muscles of the workshop")
        return np.array([index[name] for name in muscles])


@functools.lru_cache(maxsize=1)
def wrist_geometry() -> WristGeometry:
    """The shipped surrogate, read once per process."""
    return WristGeometry(GEOMETRY_FILE)
