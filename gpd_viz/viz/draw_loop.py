"""The one thread that changes what browsers see.

Every scene and GUI update of the app runs on a :class:`DrawLoop`'s thread: viser's
callbacks and the planner's worker threads only hand it commands. It runs, in order:

- commands (:meth:`DrawLoop.post`), first in first out; a command posted under a key
  replaces the one of that key still waiting, so a thread that is ahead (a worker
  streaming steps) leaves only its newest state to draw;
- the redraw of what the sliders ask for (:meth:`DrawLoop.want`), coalesced: however
  often it is asked for, it is drawn once, after the commands posted before it; while
  ``throttle()`` holds (a run streaming), at most once per ``interval``, and at once
  when it stops holding;
- one animation (:meth:`DrawLoop.animate`): an iterator whose every step updates the
  scene and yields the seconds until its next step.

Since nothing else touches the scene, a command that replaces nodes can never race
an animation or a redraw that still holds the old ones.
"""

from __future__ import annotations

import functools
import sys
import threading
import time
import traceback
from collections.abc import Callable, Hashable, Iterator


class DrawLoop:
    def __init__(
        self,
        draw: Callable[[], None],
        throttle: Callable[[], bool] = lambda: False,
        interval: float = 0.0,
        name: str = "gpd-draw",
    ):
        """``draw`` redraws; ``throttle`` (called on the loop's thread) says whether to space redraws by
        ``interval`` seconds."""
        self._draw, self._throttle, self._interval = draw, throttle, interval
        self._wake = threading.Condition()
        self._commands: dict[Hashable, Callable[[], None]] = {}
        self._wanted = False
        self._next_draw = 0.0  # time.monotonic() before which a throttled redraw waits
        self._animation: Iterator[float] | None = None
        self._next_frame = 0.0
        self._thread = threading.Thread(target=self._loop, daemon=True, name=name)
        self._thread.start()

    @property
    def on_loop(self) -> bool:
        """Whether the calling thread is the loop's."""
        return threading.current_thread() is self._thread

    def post(self, command: Callable[[], None], key: Hashable | None = None) -> None:
        """Run ``command`` on the loop's thread; with a ``key``, in place of a waiting command of that key."""
        with self._wake:
            self._commands[object() if key is None else key] = command
            self._wake.notify()

    def call(self, command: Callable[[], object]) -> object:
        """Run ``command`` on the loop's thread and return its result (its exception is raised here).

        For threads other than the loop's (on the loop's own thread the command runs at once); the
        planner's workers never call it, so the loop never waits for them while they wait for it.
        """
        if self.on_loop:
            return command()
        done = threading.Event()
        outcome: list = [None, None]

        def run() -> None:
            try:
                outcome[0] = command()
            except BaseException as e:  # noqa: BLE001 - handed to the caller
                outcome[1] = e
            finally:
                done.set()

        self.post(run)
        done.wait()
        if outcome[1] is not None:
            raise outcome[1]
        return outcome[0]

    def want(self) -> None:
        """Ask for a redraw."""
        with self._wake:
            self._wanted = True
            self._wake.notify()

    def animate(self, frames: Iterator[float]) -> None:
        """Play ``frames`` (on the loop's thread): each ``next`` draws one frame and returns the delay to the
        next. Replaces the animation playing, if any."""
        with self._wake:
            self._animation, self._next_frame = frames, time.monotonic()
            self._wake.notify()

    def stop_animation(self) -> None:
        with self._wake:
            self._animation = None

    @property
    def animating(self) -> bool:
        with self._wake:
            return self._animation is not None

    def _wait(self) -> tuple[list[Callable[[], None]], Iterator[float] | None, bool]:
        """Block until there is work; return the commands, the animation if its frame is due, and whether
        to redraw."""
        with self._wake:
            while True:
                now = time.monotonic()
                commands = list(self._commands.values())
                self._commands.clear()
                frame_due = self._animation is not None and now >= self._next_frame
                # The spacing holds only while throttled: the draw that follows a run's end is not held back.
                draw_due = self._wanted and (now >= self._next_draw or not self._guarded(self._throttle))
                if commands or frame_due or draw_due:
                    if draw_due:
                        self._wanted = False
                    return commands, self._animation if frame_due else None, draw_due
                deadlines = ([self._next_frame] if self._animation is not None else []) + (
                    [self._next_draw] if self._wanted else []
                )
                self._wake.wait(min(deadlines) - now if deadlines else None)

    def _loop(self) -> None:
        while True:
            commands, animation, draw = self._wait()
            for command in commands:
                self._guarded(command)
            if animation is not None:
                self._guarded(functools.partial(self._frame, animation))
            if draw:
                self._guarded(self._draw)
                throttled = self._guarded(self._throttle)
                self._next_draw = time.monotonic() + (self._interval if throttled else 0.0)

    def _frame(self, animation: Iterator[float]) -> None:
        with self._wake:
            if self._animation is not animation:  # stopped by a command that ran just before this frame
                return
        try:
            delay = next(animation)
        except StopIteration:
            delay = None
        with self._wake:
            if self._animation is not animation:  # a command stopped or replaced it meanwhile
                return
            if delay is None:
                self._animation = None
            else:
                self._next_frame = time.monotonic() + delay

    @staticmethod
    def _guarded(work: Callable[[], object]) -> object:
        try:
            return work()
        except Exception as e:  # noqa: BLE001 - a drawing bug must not end the drawing thread
            print(f"gpd_viz: drawing failed: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
            traceback.print_exc()
            return None
