"""Signal deferral: one mechanism for the recorder's writes and the video writer's ffmpeg calls."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from twin import interrupts


def _signal_self(signum: int) -> None:
    os.kill(os.getpid(), signum)
    time.sleep(0.05)  # the handler has run by now (between these bytecodes)


def test_a_signal_inside_a_deferred_section_waits_for_its_end() -> None:
    reached = False
    before = signal.getsignal(signal.SIGTERM)
    with interrupts.raised():
        with pytest.raises(interrupts.Interrupted) as e:
            with interrupts.deferred():
                _signal_self(signal.SIGTERM)
                reached = True
    assert reached and e.value.signum == signal.SIGTERM and e.value.exit_status == 143
    assert signal.getsignal(signal.SIGTERM) == before  # the previous handler is back


def test_outside_a_section_the_signal_raises_at_once() -> None:
    reached = False
    with interrupts.raised():
        with pytest.raises(interrupts.Interrupted) as e:
            _signal_self(signal.SIGINT)
            reached = True
    assert not reached and e.value.exit_status == 130


def test_nested_sections_deliver_once_when_the_outermost_ends() -> None:
    steps = []
    with interrupts.raised():
        with pytest.raises(interrupts.Interrupted):
            with interrupts.deferred():
                with interrupts.deferred():
                    _signal_self(signal.SIGINT)
                    steps.append("inner")
                steps.append("outer")  # the inner end delivers nothing
            steps.append("after")
    assert steps == ["inner", "outer"]


def test_only_the_first_signal_is_raised_while_cleaning_up() -> None:
    cleaned = False
    with interrupts.raised():
        with pytest.raises(interrupts.Interrupted) as e:
            try:
                _signal_self(signal.SIGTERM)
            finally:
                _signal_self(signal.SIGINT)  # a second Ctrl-C during the clean-up is ignored
                cleaned = True
    assert cleaned and e.value.signum == signal.SIGTERM


def test_without_raised_the_previous_handler_gets_the_signal() -> None:
    # what the video writer relies on outside `twin run`/`twin render`: Python's own SIGINT handler
    # (installed here if the tests inherited SIGINT ignored, as a shell's background job does)
    inherited = signal.getsignal(signal.SIGINT)
    if inherited is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        reached = False
        with pytest.raises(KeyboardInterrupt):
            with interrupts.deferred():
                _signal_self(signal.SIGINT)
                reached = True
        assert reached and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_discard_drops_the_signal() -> None:
    with interrupts.raised():
        with interrupts.deferred(discard=True):
            _signal_self(signal.SIGINT)
    noted = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: noted.append(signum))
    try:
        with interrupts.deferred(discard=True):
            _signal_self(signal.SIGTERM)
        assert noted == []
        _signal_self(signal.SIGTERM)  # the handler is back
        assert noted == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_sections_in_other_threads_touch_no_handler() -> None:
    seen = []

    def worker() -> None:
        with interrupts.deferred():
            seen.append(signal.getsignal(signal.SIGINT))

    with interrupts.raised():
        mine = signal.getsignal(signal.SIGINT)
        t = threading.Thread(target=worker)
        t.start()
        t.join()
    assert seen == [mine]
