"""Runs the planner's streams on a worker thread, so the server answers browsers meanwhile.

A :class:`Worker` pulls records from a generator and hands each to a callback. It runs
freely (Run) or one record per :meth:`Worker.allow` (Step); the GUI never waits for it.
Errors end the worker and go to ``on_error`` as text, never up into viser's threads.
The callbacks run on the worker thread: in the app they compute and post their results
to the draw loop (:mod:`gpd_viz.viz.draw_loop`), and never touch the scene or the GUI.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable, Iterator


class Worker:
    def __init__(
        self,
        records: Callable[[], Iterator],
        on_record: Callable,
        on_done: Callable[[object], None],
        on_error: Callable[[str], None],
        free: bool = True,
    ):
        """``records`` builds the generator on the worker thread (loading a model takes a moment);
        ``on_done`` gets the generator's return value."""
        self._records = records
        self._on_record, self._on_done, self._on_error = on_record, on_done, on_error
        self._free = free
        self._credits = 0  # records allowed while not free
        self._wake = threading.Condition()
        self._cancelled = False
        self._thread = threading.Thread(target=self._run, daemon=True, name="gpd-worker")

    def start(self) -> Worker:
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def allow(self, records: int = 1) -> None:
        """Let ``records`` more records through (Step)."""
        with self._wake:
            self._credits += records
            self._wake.notify()

    def run_free(self) -> None:
        """Stop pausing between records (Run after some Steps)."""
        with self._wake:
            self._free = True
            self._wake.notify()

    def cancel(self) -> None:
        with self._wake:
            self._cancelled = True
            self._wake.notify()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _next_allowed(self) -> bool:
        with self._wake:
            while not (self._free or self._credits or self._cancelled):
                self._wake.wait()
            if self._cancelled:
                return False
            if not self._free:
                self._credits -= 1
            return True

    def _run(self) -> None:
        try:
            records = self._records()
            while self._next_allowed():
                try:
                    record = next(records)
                except StopIteration as done:
                    self._on_done(done.value)
                    return
                self._on_record(record)
        except Exception as e:  # noqa: BLE001 - whatever the planner raises is shown, and the server lives on
            traceback.print_exc()
            self._on_error(f"{type(e).__name__}: {e}")
        finally:
            # The callbacks close over this worker (a run's on_record calls run_free) and over the run's
            # records: kept, that cycle would hold a whole run until the cyclic collector's rare full pass.
            self._records = self._on_record = self._on_done = self._on_error = None
