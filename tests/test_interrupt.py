"""Ctrl-C is never lost: a SIGINT whose KeyboardInterrupt a library swallowed stops the command at
its next step (gmctl.cli.interrupt); the pty test of test_terminal presses the key for real."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest
from test_dream import SMALL
from test_execute import ball_grasp_record

import gmctl.workflow.dream
import gmctl.workflow.execute
from gmctl.cli.interrupt import interrupted, raise_if_interrupted, sticky_interrupts
from gmctl.objects import load_object
from gmctl.store import Store


def _swallowed_sigint() -> None:
    """A SIGINT to this process whose KeyboardInterrupt is caught, as trimesh's ``nearby_faces``
    catches it (``except BaseException``) and goes on."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)  # the handler runs (and raises) inside the sleep
    except BaseException:  # noqa: BLE001 - what the library does
        pass


def test_a_swallowed_interrupt_is_raised_at_the_next_step():
    with sticky_interrupts():
        raise_if_interrupted()  # nothing pending: no raise
        _swallowed_sigint()
        assert interrupted()
        with pytest.raises(KeyboardInterrupt):
            raise_if_interrupted()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    with sticky_interrupts():
        assert not interrupted()  # a new command starts afresh
        raise_if_interrupted()


@pytest.mark.parametrize("display", ["progress", "evolve"])
def test_each_progress_step_raises_a_swallowed_interrupt(display):
    """The steps of every progress display (plan's, dream's, evolve's generations) stop the
    command; without a terminal the display is silent but its steps still check."""
    from gmctl.cli.common import progress
    from gmctl.cli.evolve import _progress_bar

    with sticky_interrupts():
        if display == "progress":
            with progress("planning", 3) as advance:
                advance()
                _swallowed_sigint()
                with pytest.raises(KeyboardInterrupt):
                    advance(to=2)
        else:
            with _progress_bar(3) as (advance, _log):
                advance(1)
                _swallowed_sigint()
                with pytest.raises(KeyboardInterrupt):
                    advance(2)


def test_an_ignored_sigint_stays_ignored():
    """A parent that made gmctl ignore SIGINT (nohup, a shell's background job) is obeyed."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with sticky_interrupts():
            os.kill(os.getpid(), signal.SIGINT)
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert not interrupted()
            raise_if_interrupted()
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.fixture(scope="module")
def grasps():
    record = ball_grasp_record(load_object("ball"))
    return "".join(json.dumps(record) + "\n" for _ in range(5))


def test_execute_stops_after_the_grasp_whose_interrupt_a_library_swallowed(cli, tmp_path, grasps, monkeypatch):
    executed = []
    real = gmctl.workflow.execute.execute_grasp

    def execute_and_swallow(*args, **kwargs):
        outcome = real(*args, **kwargs)
        executed.append(outcome)
        if len(executed) == 2:
            _swallowed_sigint()  # Ctrl-C while the second grasp runs, lost inside a library
        return outcome

    monkeypatch.setattr(gmctl.workflow.execute, "execute_grasp", execute_and_swallow)
    store = tmp_path / "store"
    result = cli(["execute", "--store", store, "-"], input=grasps)
    assert result.exit_code == 130, result.stderr
    assert result.stderr.strip().splitlines()[-1] == "gmctl: aborted"
    # the second outcome, finished when the key was pressed, is printed; no third grasp is tried
    assert len(executed) == 2 and len(result.ndjson()) == 2
    assert not Store(store).experience_batches()  # the batch is written at the end only


def test_a_generation_written_before_a_swallowed_interrupt_gets_its_record(cli, tmp_path, monkeypatch):
    """``dream --json`` interrupted while it finishes: the generation is in the store, so its record
    is printed (it was lost: the interrupt was raised before the record) and the exit is 130."""
    real = gmctl.workflow.dream.dream_store

    def dream_and_swallow(*args, **kwargs):
        result = real(*args, **kwargs)
        _swallowed_sigint()  # Ctrl-C in the last moments of the dream, lost inside a library
        return result

    monkeypatch.setattr(gmctl.workflow.dream, "dream_store", dream_and_swallow)
    store = tmp_path / "store"
    result = cli(["dream", "--store", store, *SMALL, "--json"])
    assert result.exit_code == 130, result.stderr
    assert result.stderr.strip().splitlines()[-1] == "gmctl: aborted"
    (record,) = result.ndjson()
    assert record["schema"] == "gmctl.dream/1" and record["generation"] == 0
    assert Store(store).latest_generation().index == 0 and Store(store).verify().sound


def test_an_error_that_follows_an_interrupt_is_the_interrupt_not_a_bug(cli, tmp_path, grasps, monkeypatch):
    def interrupted_then_confused(*args, **kwargs):
        _swallowed_sigint()
        raise TypeError("a library's reaction to the interrupt")

    monkeypatch.setattr(gmctl.workflow.execute, "execute_grasp", interrupted_then_confused)
    result = cli(["execute", "--store", tmp_path / "store", "-"], input=grasps)
    assert result.exit_code == 130, result.stderr
    assert "internal error" not in result.stderr and "gmctl: aborted" in result.stderr
