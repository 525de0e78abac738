"""The grading run's dataset, read and filtered from the instructor's files in a child process.

Grades come from the files themselves, never from a cache entry (the dataset's or the EMG
envelopes') that another process of the same user could have written: the dataset is parsed
and its envelopes filtered again, once per class (about a second). That work imports the MAT
readers and the filters (scipy.io, scipy.signal with scipy.stats, h5py, mat-io and the pandas
it imports): about 100 MB that the grader would then hold for the whole run, beside the
references and every submission's replies (issue 23: the grader's peak under 300 MB). A
forked child does it and sends back the dataset with its data-only inputs already computed
(:func:`workshop_lib.model.chain.dataset_geometry`, kept on ``dataset.derived``), so the
grader's process never imports them.

The child runs our own code on the instructor's data (no submission byte reaches it): it is
inside the trust boundary of THREAT_MODEL.md, and its reply is the Dataset object itself.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from pathlib import Path

from ..data.dataset import Dataset


def load_fresh_dataset(folder: str | Path | None) -> Dataset:
    """The dataset of ``folder`` (None: where ``load_dataset`` looks) read from its files,
    every cache off, with its envelopes and moment-arm slopes computed.

    Raises
    ------
    workshop_lib.errors.DataError
        As :func:`workshop_lib.data.reading.load_dataset` does: the file, the variable and
        what was expected, in one line.
    """
    # fork, not spawn: a spawned child would run ``python -m workshop_lib``'s __main__ (the
    # whole command line) again. The grader has started no thread yet.
    context = multiprocessing.get_context("fork")
    with concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=context) as child:
        return child.submit(_read_and_filter, folder).result()


def _read_and_filter(folder: str | Path | None) -> Dataset:
    from ..data.caches import turn_caches_off
    from ..data.reading import load_dataset
    from ..model.chain import dataset_geometry

    turn_caches_off()
    dataset = load_dataset(folder)
    dataset_geometry(dataset)
    return dataset
