"""Run the prioritizer beside the control loop: the loop submits, and never waits for a fit.

``PrioritizerWorker(prioritizer)`` starts a daemon thread; ``submit(...)`` replaces any job
not yet started (only the newest viewpoints matter) and returns at once; ``latest()``
returns the newest finished :class:`Priorities` (or None) without blocking on a fit. With
``synchronous=True`` ``submit`` runs the fit inline instead, so lockstep runs with the same
seed give the same results.

scikit-learn's OpenMP/BLAS pools are pinned to ``threads`` (threadpoolctl) around every fit:
on a busy 2-core machine their default spin-waiting threads stall the control loop.
threadpoolctl limits are process-wide while a fit runs.

A fit that raises (it should not: inputs are validated at ``submit``) is counted in
``errors`` with its message in ``last_error``; the worker keeps serving.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
from threadpoolctl import ThreadpoolController

from fp_flight.fp.priorities import Priorities
from fp_flight.fp.prioritizer import FrontierPrioritizer, check_inputs

_Job = tuple[np.ndarray, np.ndarray, np.ndarray, int]


class PrioritizerWorker:
    """Background (or inline) runner of one ``FrontierPrioritizer``; see the module doc."""

    def __init__(
        self, prioritizer: FrontierPrioritizer, synchronous: bool = False, threads: int = 1
    ) -> None:
        self.prioritizer = prioritizer
        self.synchronous = synchronous
        self.threads = threads
        self._pools = ThreadpoolController()  # scanning the loaded libraries costs ~3 ms
        self.submitted = 0
        self.completed = 0
        self.replaced = 0
        self.errors = 0
        self.last_error: str | None = None
        self._latest: Priorities | None = None
        self._pending: _Job | None = None
        self._cond = threading.Condition()
        self._closed = False
        self._busy = False
        self._thread: threading.Thread | None = None
        if not synchronous:
            self._thread = threading.Thread(target=self._run, name="fp-prioritizer", daemon=True)
            self._thread.start()

    def submit(
        self, positions: np.ndarray, gains: np.ndarray, robot_position: np.ndarray,
        stamp_ns: int,
    ) -> None:
        """Queue a prioritization of viewpoints (N, 3) with gains (N,) for the robot at (3,)
        (world ENU m) observed at mission time ``stamp_ns``; bad input raises ValueError here."""
        job = (*check_inputs(positions, gains, robot_position), int(stamp_ns))
        job = (job[0].copy(), job[1].copy(), job[2].copy(), job[3])
        self.submitted += 1
        if self.synchronous:
            self._execute(job)
            return
        with self._cond:
            if self._closed:
                raise RuntimeError("PrioritizerWorker is closed")
            if self._pending is not None:
                self.replaced += 1
            self._pending = job
            self._cond.notify()

    def latest(self) -> Priorities | None:
        """The newest finished result (``stamp_ns`` set), or None; never waits for a fit."""
        return self._latest

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no job is pending or running (for tests and shutdown); True if idle."""
        with self._cond:
            return self._cond.wait_for(lambda: self._pending is None and not self._busy, timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Stop the thread (a running fit finishes first; a pending job is dropped)."""
        with self._cond:
            self._closed = True
            self._pending = None
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)

    def __enter__(self) -> PrioritizerWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _execute(self, job: _Job) -> None:
        pos, gains, robot, stamp = job
        try:
            with self._pools.limit(limits=self.threads):
                pr = self.prioritizer.prioritize(pos, gains, robot)
        except Exception as exc:  # keep serving; the control loop keeps the last result
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return
        self._latest = dataclasses.replace(pr, stamp_ns=stamp)
        self.completed += 1

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._closed)
                if self._closed:
                    return
                job, self._pending = self._pending, None
                self._busy = True
            try:
                self._execute(job)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()
