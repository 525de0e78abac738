"""The checked grid behind :func:`.geometry.checked_trajectory`: a model posed at grid
nodes along the one angle that varies, cubic splines between them, checked at every midpoint
and refined where the check misses (:mod:`.geometry` says how).

Where the time goes, and what is done about it (issue 16):

* the nodes and the refined intervals are shared among worker processes, one per core
  (:func:`worker_count`). The workers are forked from this process after the model is loaded,
  so each has its own copy of it (OpenSim objects do not pickle) without loading it again;
  only angles and arrays travel between processes. Where ``fork`` is not available (Windows;
  macOS, where it is unsafe) one process does it all. The result is the same either way: each
  node and each interval is computed by the same code from the same pose;
* the nodes' values, and those at the refinement nodes of the intervals that were refined,
  are kept in the user's cache folder (:class:`GridCache`, :mod:`.caches`), keyed by the model
  file's bytes, the OpenSim version, the grid's axis, fixed angle and step, and
  :data:`GRID_CACHE_VERSION`: another recording of the same model and task reads them instead
  of posing OpenSim, and computes only what lies outside what is kept (nodes beyond its range,
  and the values at its own sample angles where a quantity is computed directly). A changed
  byte of the model gives another key; ``WORKSHOP_CACHE=0`` (or ``cache=False``) turns it off.
"""

from __future__ import annotations

import multiprocessing
import os
import sys

import numpy as np

from ..data.caches import caches_enabled, content_key, keep_in_cache, user_cache_dir
from ..errors import WorkshopError

#: Grid steps (rad) to choose from: the largest that gives at least
#: :data:`MIN_GRID_INTERVALS` intervals over the largest angle (0.01 rad for 1.2 rad flexion,
#: 0.0025 rad for 0.17 rad deviation). Fixed values, so recordings of one task share nodes.
GRID_STEPS_RAD = (0.01, 0.005, 0.0025, 0.001, 0.0005, 0.00025, 0.0001)
MIN_GRID_INTERVALS = 60
#: Interpolation tolerance (m): a grid interval whose check misses it is refined, then
#: computed directly where the finest check still misses it.
DEFAULT_TOLERANCE_M = 1e-9
#: Refinement of a flagged grid interval: local grids of 2**level sub-intervals, in turn.
REFINE_LEVELS = (3, 4)
#: Their checks must meet this fraction of the tolerance (a midpoint check only estimates the
#: error, and a refined interval is one where it was hard to meet).
REFINE_TOLERANCE_FACTOR = 0.25
#: A quantity whose check at one level misses by more than this factor over what the finer
#: levels could still bring (a cubic spline's error shrinks 16x when its step halves) goes
#: straight to direct computation. On the team recordings no such quantity ever passed a finer
#: level: the outputs are the same, without the finer nodes' OpenSim calls.
REFINE_HOPELESS_FACTOR = 4.0
#: Bump when what a grid node holds changes: cached grids of older versions are then ignored.
GRID_CACHE_VERSION = 1
#: Parts per worker that the nodes and the refined intervals are split into (load balance
#: and a progress bar that moves).
PARTS_PER_WORKER = 6

#: The model the worker processes pose: set before they are forked, so each inherits it.
_MODEL = None


def _progress_bar(show, total, description):
    if not show:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=description, unit="pose", leave=False)


# ---------------------------------------------------------------------------------------------
# Worker processes

def fork_available():
    """True where worker processes can be forked safely (Linux and the like)."""
    return ("fork" in multiprocessing.get_all_start_methods()
            and not sys.platform.startswith(("win", "darwin")))


def worker_count(requested=None):
    """How many processes share the grid: ``requested``, else one per core this process may
    use (1 where processes cannot be forked)."""
    if requested is not None:
        if int(requested) < 1:
            raise WorkshopError(f"--workers must be 1 or more, got {requested}")
        return int(requested) if fork_available() else 1
    if not fork_available():
        return 1
    cores = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
             else os.cpu_count())
    return max(1, cores or 1)


class _Workers:
    """``map`` over parts in forked processes that inherit :data:`_MODEL`, or in this one."""

    def __init__(self, model, workers):
        global _MODEL
        _MODEL = model
        if workers > 1 and hasattr(model, "prepare"):
            model.prepare()         # once here, not in every worker
        self.workers = workers
        self._pool = None

    def map(self, function, parts, done=None):
        """[function(part) for part in parts], in order; ``done(part)`` as each finishes."""
        parts = [part for part in parts if len(part)]
        if self.workers <= 1 or len(parts) <= 1:
            results = []
            for part in parts:
                results.append(function(part))
                if done is not None:
                    done(part)
            return results
        # Imported here, not at the top: Pyodide (the JupyterLite site) has no process pools,
        # and the one-process path above is all it runs.
        from concurrent.futures import ProcessPoolExecutor
        from concurrent.futures.process import BrokenProcessPool

        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers,
                                             mp_context=multiprocessing.get_context("fork"))
        try:
            futures = [self._pool.submit(function, part) for part in parts]
            results = []
            for future, part in zip(futures, parts):
                results.append(future.result())
                if done is not None:
                    done(part)
            return results
        except BrokenProcessPool:
            raise WorkshopError("an OpenSim worker process stopped unexpectedly; run again "
                                "with --workers 1 to compute in one process") from None

    def close(self):
        global _MODEL
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        self._pool, _MODEL = None, None


def _split(items, parts):
    """``items`` in ``parts`` interleaved lists (neighbours cost alike: spread them)."""
    return [items[k::parts] for k in range(parts)]


def _posed(along_flexion, fixed, value):
    return (value, fixed) if along_flexion else (fixed, value)


def _node_part(part):
    """Worker: the model's values at the grid nodes ``part`` [(flexion, deviation), ...]."""
    model = _MODEL
    if model is None:
        raise RuntimeError("a grid worker without the model (it is set before the fork)")
    return np.array([model.geometry(flexion, deviation) for flexion, deviation in part])


def _refine_part(part):
    """Worker: :func:`_refine_interval` of each item of ``part``."""
    return [(item[0], *_refine_interval(_MODEL, *item[1:])) for item in part]


# ---------------------------------------------------------------------------------------------
# The nodes, from memory, the cache folder or OpenSim

def cache_root():
    """The grid cache's folder (see :mod:`workshop_lib.data.caches`)."""
    return user_cache_dir("msk_geometry")


def _cache_path(model, along_flexion, fixed, step):
    """The cache file of this grid, or None for a model that does not say what it is."""
    identity = getattr(model, "cache_identity", None)
    if identity is None:
        return None
    files, extra = identity()
    key = content_key(files, f"grid v{GRID_CACHE_VERSION}", *extra,
                      "flexion" if along_flexion else "deviation", repr(float(fixed)),
                      repr(float(step)))
    return cache_root() / f"{key}.npz"


class GridCache:
    """One grid's cache file: its nodes' values and its refined intervals' tables.

    Nodes are kept as one contiguous run (node k at k·step/2 rad; every grid holds 0, so the
    runs of two recordings overlap and their union is kept); a refined interval (absolute
    index j: from j·step to (j+1)·step) as its table of refinement nodes, NaN where a quantity
    was not needed. ``path`` None: nothing is read or kept.
    """

    def __init__(self, path, shape):
        self.path, self.shape = path, shape
        self.first, self.nodes, self.tables, self.changed = 0, np.empty((0, *shape)), {}, False
        if path is None or not path.is_file():
            return
        try:
            with np.load(path) as stored:
                first, nodes = int(stored["first"]), stored["values"]
                tables = dict(zip(stored["intervals"].tolist(), stored["tables"]))
        except (OSError, ValueError, KeyError):
            return                          # unreadable: computed again and rewritten
        if nodes.shape[1:] == shape:
            self.first, self.nodes, self.tables = first, nodes, tables

    def node_values(self, indices):
        """The kept values at the nodes ``indices``, NaN where none is kept."""
        values = np.full((len(indices), *self.shape), np.nan)
        inside = (indices >= self.first) & (indices < self.first + len(self.nodes))
        values[inside] = self.nodes[indices[inside] - self.first]
        return values

    def add_nodes(self, indices, values):
        """Keep the union of the kept nodes and these (only these if a gap lies between)."""
        first = min(int(indices[0]), self.first) if len(self.nodes) else int(indices[0])
        last = max(int(indices[-1]), self.first + len(self.nodes) - 1)
        union = np.full((last - first + 1, *self.shape), np.nan)
        union[self.first - first: self.first - first + len(self.nodes)] = self.nodes
        union[indices - first] = values
        if np.isnan(union).any():
            first, union = int(indices[0]), values
        self.first, self.nodes, self.changed = first, union, True

    def table(self, interval, columns, rows):
        """The kept refinement table of ``interval`` for ``columns``, (rows, len(columns))."""
        kept = self.tables.get(interval)
        return (np.full((rows, len(columns)), np.nan) if kept is None
                else kept[:, columns].copy())

    def add_table(self, interval, columns, table):
        kept = self.tables.setdefault(interval, np.full((len(table), int(np.prod(self.shape))),
                                                        np.nan))
        new = np.isnan(kept[:, columns]) & ~np.isnan(table)
        if new.any():
            kept[:, columns] = np.where(new, table, kept[:, columns])
            self.changed = True

    def save(self):
        if self.path is None or not self.changed:
            return
        intervals = sorted(self.tables)
        rows = next(iter(self.tables.values())).shape if self.tables else (0, 0)
        tables = (np.array([self.tables[j] for j in intervals]) if intervals
                  else np.empty((0, *rows)))

        def write(handle):
            np.savez(handle, first=self.first, values=self.nodes,
                     intervals=np.array(intervals, dtype=np.int64), tables=tables)

        keep_in_cache(self.path, write)      # an unwritable cache: kept in memory only


def _node_values(model, workers, along_flexion, fixed, step, indices, kept, bar):
    """The model's values at the nodes ``indices`` (node k is at k·step/2 rad), shape
    (len(indices), K, M), and where they came from (e.g. "485 from the cache"): the
    :class:`GridCache` ``kept``, the model's memory of poses, else OpenSim in the workers."""
    angles = indices * (step / 2)
    values = kept.node_values(indices)
    memory = getattr(model, "geometry_cache", None)
    n_cached = int(np.isfinite(values[:, 0, 0]).sum())
    for i, value in enumerate(angles):
        if memory is not None and np.isnan(values[i, 0, 0]):
            known = memory.get(_posed(along_flexion, fixed, float(value)))
            if known is not None:
                values[i] = known
    missing = np.flatnonzero(np.isnan(values[:, 0, 0]))
    if bar is not None:
        bar.update(len(indices) - len(missing))
    parts = _split([_posed(along_flexion, fixed, float(angles[i])) for i in missing],
                   workers.workers * PARTS_PER_WORKER)
    order = [i for k in range(len(parts)) for i in missing[k::len(parts)]]
    results = workers.map(_node_part, parts, None if bar is None else
                          lambda part: bar.update(len(part)))
    if results:
        values[order] = np.concatenate(results)
    if memory is not None:
        for node in missing:
            memory[_posed(along_flexion, fixed, float(angles[node]))] = values[node].copy()
    if n_cached < len(indices):
        kept.add_nodes(indices, values)
    counts = ((n_cached, "from the cache"),
              (len(indices) - n_cached - len(missing), "from memory"),
              (len(missing), "computed"))
    return values, ", ".join(f"{n} {how}" for n, how in counts if n)


# ---------------------------------------------------------------------------------------------
# The grid

def grid_geometry(model, flexion, deviation, step, tolerance_m, progress, workers=None,
                  cache=True):
    """Every quantity of ``model`` at every sample, from the checked grid along the angle that
    varies (the other is constant). ``workers``: processes (default :func:`worker_count`);
    ``cache``: read and keep the nodes in the cache folder. Returns (values (N, K, M), info)
    as :func:`.geometry.checked_trajectory`."""
    from scipy.interpolate import CubicSpline

    along_flexion = bool(np.ptp(flexion) > 0)
    angle = flexion if along_flexion else deviation
    fixed = float((deviation if along_flexion else flexion)[0])
    if step is None:
        largest = float(np.max(np.abs(angle)))
        step = next((s for s in GRID_STEPS_RAD if largest / s >= MIN_GRID_INTERVALS),
                    GRID_STEPS_RAD[-1])

    # Nodes at multiples of the step (0, the rest pose, is one) covering the range, and
    # every midpoint: the fine grid has step/2.
    low, high = int(np.floor(angle.min() / step)), int(np.ceil(angle.max() / step))
    high = max(high, low + 2)
    indices = np.arange(2 * low, 2 * high + 1)
    fine = indices * (step / 2)
    n_intervals = high - low
    bar = _progress_bar(progress, len(fine), "OpenSim (grid)")
    kept = GridCache(_cache_path(model, along_flexion, fixed, step)
                     if cache and caches_enabled() else None,
                     (len(model.quantity_names), len(model.muscles)))
    finest = 2 ** REFINE_LEVELS[-1]
    pool = _Workers(model, worker_count(workers))
    try:
        values, source = _node_values(model, pool, along_flexion, fixed, step, indices, kept,
                                      bar)
        flat = values.reshape(len(fine), -1)          # column = (quantity, muscle)

        # Check: a spline through the coarse nodes, at each midpoint.
        coarse = CubicSpline(fine[::2], flat[::2], axis=0)
        check = np.abs(coarse(fine[1::2]) - flat[1::2])     # (intervals, columns)
        flagged = check > tolerance_m
        error_estimate = float(check[~flagged].max()) if np.any(~flagged) else 0.0

        # Interpolate each column on its runs of good intervals with the fine nodes (the
        # columns whose checks passed in the same intervals together: one spline each run).
        interval = np.clip(np.floor(angle / step).astype(int) - low, 0, n_intervals - 1)
        out = np.empty((angle.shape[0], flat.shape[1]))
        alike: dict[bytes, list[int]] = {}
        for column in range(flat.shape[1]):
            alike.setdefault(flagged[:, column].tobytes(), []).append(column)
        for members in alike.values():
            columns = np.array(members)
            good = ~flagged[:, columns[0]]
            start = 0
            while start < n_intervals:
                if not good[start]:
                    start += 1
                    continue
                stop = start
                while stop < n_intervals and good[stop]:
                    stop += 1
                nodes = slice(2 * start, 2 * stop + 1)
                spline = CubicSpline(fine[nodes], flat[nodes][:, columns], axis=0)
                samples = np.flatnonzero((interval >= start) & (interval < stop))
                out[np.ix_(samples, columns)] = spline(angle[samples])
                start = stop

        # Flagged intervals: refined for their flagged quantities only (_refine_interval),
        # those with samples in them, shared among the workers.
        todo = []
        for i in range(n_intervals):
            samples = np.flatnonzero(interval == i)
            if flagged[i].any() and samples.size:
                columns = np.flatnonzero(flagged[i])
                todo.append((i, along_flexion, fixed, fine[2 * i: 2 * i + 3],
                             flat[2 * i: 2 * i + 3, columns], columns, angle[samples],
                             tolerance_m, kept.table(low + i, columns, finest + 1)))
        if bar is not None:
            bar.total = len(fine) + len(todo)
            bar.refresh()
        parts = _split(todo, pool.workers * PARTS_PER_WORKER)
        results = pool.map(_refine_part, parts, None if bar is None else
                           lambda part: bar.update(len(part)))
    finally:
        pool.close()
        if bar is not None:
            bar.close()
    direct = refined = 0
    for i, refined_here, direct_here, error_here, filled, table in (r for part in results
                                                                     for r in part):
        samples, columns = np.flatnonzero(interval == i), np.flatnonzero(flagged[i])
        out[np.ix_(samples, columns)] = filled
        kept.add_table(low + i, columns, table)
        refined, direct = refined + refined_here, direct + direct_here
        error_estimate = max(error_estimate, error_here)
    kept.save()
    out = out.reshape(angle.shape[0], len(model.quantity_names), len(model.muscles))
    return out, dict(method="grid", poses=len(fine), direct_values=direct,
                     refined_values=refined, error_estimate_m=error_estimate,
                     grid_nodes=source, workers=pool.workers,
                     notes=[f"{int(flagged.sum())} of {flagged.size} interval checks missed "
                            f"{tolerance_m:g} {model.unit}: those intervals were refined "
                            f"({refined} values), {direct} values computed directly"])


def _refine_interval(model, along_flexion, fixed, ends, end_values, columns, angles,
                     tolerance_m, table):
    """The values of the quantities ``columns`` at ``angles`` (the samples of one grid interval
    whose check missed the tolerance), shape (len(angles), len(columns)).

    Local grids of 2**level sub-intervals (REFINE_LEVELS), of the flagged quantities only, are
    checked like the coarse grid (a spline through every other node, at the others) but to
    REFINE_TOLERANCE_FACTOR of the tolerance; a quantity that passes is interpolated through
    that level's nodes, one whose finest check still misses (or whose check misses by so much
    that no finer level can pass, REFINE_HOPELESS_FACTOR) is computed at every distinct sample
    angle. ``ends`` are the interval's start, midpoint and end (rad), ``end_values``
    their values (3 x len(columns)), ``table`` the values at the refinement nodes known already
    (2**REFINE_LEVELS[-1] + 1 rows, NaN where unknown; from the cache). Returns (values computed
    at refinement nodes, values computed directly, largest check error kept in m, the values,
    the table).
    """
    from scipy.interpolate import CubicSpline

    n_muscles = len(model.muscles)
    out = np.empty((angles.size, columns.size))

    def values_of(wanted):                  # at the model's current pose
        if hasattr(model, "quantities"):
            return model.quantities(wanted)
        return [model.quantity(column // n_muscles, column % n_muscles) for column in wanted]

    finest = 2 ** REFINE_LEVELS[-1]
    nodes = np.linspace(ends[0], ends[2], finest + 1)
    table = np.array(table, dtype=np.float64)
    table[[0, finest // 2, finest]] = end_values
    remaining, hopeless = np.arange(columns.size), []
    refined, error_estimate = 0, 0.0
    for position, level in enumerate(REFINE_LEVELS):
        left = len(REFINE_LEVELS) - 1 - position          # finer levels after this one
        rows = np.arange(0, finest + 1, finest >> level)
        for row in rows:
            missing = remaining[np.isnan(table[row, remaining])]
            if missing.size:
                model.set_pose(*_posed(along_flexion, fixed, nodes[row]))
                table[row, missing] = values_of(columns[missing])
                refined += missing.size
        check_rows, test_rows = rows[::2], rows[1::2]
        predicted = CubicSpline(nodes[check_rows], table[np.ix_(check_rows, remaining)],
                                axis=0)(nodes[test_rows])
        error = np.abs(predicted - table[np.ix_(test_rows, remaining)]).max(axis=0)
        # Stricter than the coarse grid's check: these intervals were hard already.
        passed = error <= tolerance_m * REFINE_TOLERANCE_FACTOR
        if passed.any():
            done = remaining[passed]
            out[:, done] = CubicSpline(nodes[rows], table[np.ix_(rows, done)], axis=0)(angles)
        if passed.any():
            error_estimate = max(error_estimate, float(error[passed].max()))
        beyond = ~passed & (error > tolerance_m * REFINE_TOLERANCE_FACTOR
                            * REFINE_HOPELESS_FACTOR * 16.0 ** left)
        hopeless.extend(remaining[beyond])
        remaining = remaining[~passed & ~beyond]
        if not remaining.size:
            break
    remaining = np.sort(np.r_[remaining, hopeless].astype(int))
    if not remaining.size:
        return refined, 0, error_estimate, out, table
    distinct_angles = np.unique(angles)
    for value in distinct_angles:
        model.set_pose(*_posed(along_flexion, fixed, value))
        out[np.ix_(angles == value, remaining)] = values_of(columns[remaining])
    return refined, remaining.size * distinct_angles.size, error_estimate, out, table
