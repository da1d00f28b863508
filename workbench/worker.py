"""A session's worker thread: heavy work runs here, off viser's callback threads, one job at a time.

Jobs run in submission order. A *coalescing* job (``submit_latest``) replaces a queued job with
the same key instead of queueing behind it, so a stream of gizmo or slider updates never builds a
backlog: at most one waits while one runs, and the last pose always gets computed. *Busy* jobs
(the long actions behind buttons) switch the session's busy state on while any of them is queued
or running, which the view uses to disable its buttons.

Every labelled job, busy or not, is reported as *activity* when it starts, and the end of the
activity once the queue is empty, at least ``min_shown`` seconds later: a job too quick for the
browser to draw its "working" line still shows it.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any


@dataclass
class _Job:
    fn: Callable[[], Any]
    busy: bool
    key: str | None
    label: str
    future: Future = field(default_factory=Future)


class SessionWorker:
    """One daemon thread executing a session's jobs.

    ``on_busy(busy, label)`` is called (from the worker thread or the submitting thread) when the
    busy state changes; ``on_error(label, exc, trace)`` when a job raises (the job's future holds
    the exception too); ``on_activity(label)`` (from the worker thread) when a labelled job starts,
    and ``on_activity(None)`` when the worker is idle again, ``min_shown`` seconds [s] after the
    first report at the earliest.
    """

    def __init__(
        self,
        name: str,
        on_busy: Callable[[bool, str], None] | None = None,
        on_error: Callable[[str, BaseException, str], None] | None = None,
        on_activity: Callable[[str | None], None] | None = None,
        min_shown: float = 0.3,
    ) -> None:
        self._on_busy = on_busy
        self._on_error = on_error
        self._on_activity = on_activity
        self._min_shown = min_shown
        self._jobs: deque[_Job] = deque()
        self._cond = threading.Condition()
        self._busy_jobs = 0
        self._running = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        """Whether a busy job is queued or running."""
        with self._cond:
            return self._busy_jobs > 0

    def submit(self, fn: Callable[[], Any], *, label: str = "", busy: bool = True) -> Future:
        """Queue ``fn``; returns its future."""
        return self._enqueue(_Job(fn, busy, None, label))

    def submit_latest(self, key: str, fn: Callable[[], Any], *, label: str = "") -> Future:
        """Queue ``fn`` unless a job with ``key`` is already waiting, in which case that job now
        runs ``fn`` instead (its future is returned). Coalescing jobs are never busy."""
        with self._cond:
            for job in self._jobs:
                if job.key == key:
                    job.fn = fn
                    return job.future
        return self._enqueue(_Job(fn, False, key, label))

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until the queue is empty and no job runs; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._jobs and not self._running, timeout)

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the thread to end (after :meth:`close`); False on timeout."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def close(self) -> None:
        """Drop queued jobs and stop after the running one (does not wait)."""
        with self._cond:
            self._closed = True
            for job in self._jobs:
                job.future.cancel()
            self._jobs.clear()
            self._cond.notify_all()

    def _enqueue(self, job: _Job) -> Future:
        became_busy = False
        with self._cond:
            if self._closed:
                job.future.cancel()
                return job.future
            self._jobs.append(job)
            if job.busy:
                self._busy_jobs += 1
                became_busy = self._busy_jobs == 1
            self._cond.notify_all()
        if became_busy and self._on_busy is not None:
            self._on_busy(True, job.label)
        return job.future

    def _report_activity(self, label: str | None) -> None:
        if self._on_activity is not None:
            try:
                self._on_activity(label)
            except Exception:  # noqa: BLE001 - a failing reporter must not stop the worker
                traceback.print_exc()

    def _run(self) -> None:
        shown_since: float | None = None
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._jobs or self._closed)
                if self._closed:
                    return
                job = self._jobs.popleft()
                self._running = True
            if job.label:
                shown_since = time.monotonic() if shown_since is None else shown_since
                self._report_activity(job.label)
            if job.future.set_running_or_notify_cancel():
                try:
                    job.future.set_result(job.fn())
                except BaseException as exc:  # noqa: BLE001 - reported to the view, the thread lives on
                    job.future.set_exception(exc)
                    if self._on_error is not None:
                        try:
                            self._on_error(job.label, exc, traceback.format_exc())
                        except Exception:  # noqa: BLE001 - a failing reporter must not stop the worker
                            traceback.print_exc()
            became_idle = False
            with self._cond:
                self._running = False
                if job.busy:
                    self._busy_jobs -= 1
                    became_idle = self._busy_jobs == 0
                self._cond.notify_all()
            if became_idle and self._on_busy is not None:
                self._on_busy(False, job.label)
            if shown_since is not None:
                with self._cond:
                    left = self._min_shown - (time.monotonic() - shown_since)
                    # Keep the activity up a moment, unless another job comes to take it over.
                    self._cond.wait_for(lambda: self._jobs or self._closed, max(left, 0.0))
                    ended = not self._jobs and not self._closed
                if ended:
                    shown_since = None
                    self._report_activity(None)
