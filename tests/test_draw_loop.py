"""The app's drawing thread: commands in order, the newest of a key, coalesced redraws, animations."""

import threading
import time

import pytest

from gpd_viz.viz.draw_loop import DrawLoop


def test_commands_run_in_order_on_the_loop_and_a_key_keeps_the_newest():
    ran, draws = [], []
    loop = DrawLoop(lambda: draws.append(threading.current_thread().name), name="test-draw")
    entered, gate = threading.Event(), threading.Event()
    loop.post(lambda: (entered.set(), gate.wait()))  # holds the loop while the posts below pile up
    entered.wait()
    loop.post(lambda: ran.append("first"))
    for t in range(5):
        loop.post(lambda t=t: ran.append(f"step {t}"), key="follow")
        loop.want()
    loop.post(lambda: ran.append("last"))
    gate.set()
    assert loop.call(lambda: threading.current_thread().name) == "test-draw"
    assert ran == ["first", "step 4", "last"]  # the keyed command kept its place, with the newest content
    assert draws == ["test-draw"]  # five wants while busy: one redraw


def test_call_returns_and_raises_in_the_caller():
    loop = DrawLoop(lambda: None)
    assert loop.call(lambda: 42) == 42
    with pytest.raises(KeyError, match="missing"):
        loop.call(lambda: {}["missing"])
    assert loop.call(lambda: loop.call(lambda: "nested")) == "nested"  # on the loop, call runs at once


def test_an_animation_runs_frame_by_frame_and_stops_between_frames():
    frames = []

    def animation():
        for k in range(1000):
            frames.append(k)
            yield 0.01

    loop = DrawLoop(lambda: None)
    loop.animate(animation())
    deadline = time.monotonic() + 30
    while len(frames) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert loop.animating
    seen = loop.call(lambda: (loop.stop_animation(), len(frames))[1])
    time.sleep(0.1)
    assert len(frames) == seen >= 3 and not loop.animating
    loop.animate(iter([0.0, 0.0]))  # ends by itself
    deadline = time.monotonic() + 30
    while loop.animating and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not loop.animating


def test_a_failing_command_is_reported_and_the_loop_goes_on(capfd):
    loop = DrawLoop(lambda: None)
    loop.post(lambda: 1 / 0)
    assert loop.call(lambda: "alive") == "alive"
    assert "drawing failed: ZeroDivisionError" in capfd.readouterr().err


def test_redraws_are_spaced_while_throttled_and_the_next_comes_at_once_when_it_stops():
    """A run streaming draws at most once per interval; the draw after its end (the final step) is not held
    back to the spacing's deadline."""
    draws, streaming = [], [True]
    loop = DrawLoop(lambda: draws.append(time.monotonic()), throttle=lambda: streaming[0], interval=30.0)
    loop.want()
    deadline = time.monotonic() + 30
    while not draws and time.monotonic() < deadline:
        time.sleep(0.01)
    loop.want()
    time.sleep(0.3)
    assert len(draws) == 1  # held: the next may come 30 s after the first
    asked = time.monotonic()
    loop.post(lambda: (streaming.__setitem__(0, False), loop.want()))  # the run ends, as _run_done does
    while len(draws) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(draws) == 2 and draws[1] - asked < 5.0
