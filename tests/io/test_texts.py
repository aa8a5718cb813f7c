"""What the tool says: no Python ``None`` in its tables, a reason for an unreadable file, and a
proxy that says what it serves and that it stopped (a real process)."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from rich.console import Console

from mansoc.io.bus import free_port
from mansoc.io.console import print_story
from mansoc.io.replay import ReplayError, read_run
from tests.io.processes import mansoc


def test_the_story_names_nobody_instead_of_none() -> None:
    console = Console(record=True, width=160)
    story = {
        "name": "x",
        "complete": True,
        "status": "converged",
        "reason": "done",
        "iterations": 3,
        "error_initial": 1.0,
        "error_final": 0.5,
        "rank_final": 6,
        "epsilon_final": None,
        "phases": [],
        "attention_switches": [
            {"t": 0.0, "from": None, "to": "conditioning", "cause": "start", "latency_s": 0.0},
            {"t": 0.1, "from": "conditioning", "to": None, "cause": "done", "latency_s": 0.0},
        ],
        "contacts": [],
        "fingers": [],
        "failures": [],
    }
    print_story(story, console)
    text = console.export_text()
    assert "None" not in text
    assert text.count("(nobody)") == 2


def test_an_empty_file_is_said_to_be_empty(tmp_path: Path) -> None:
    empty = tmp_path / "run.mcap"
    empty.write_bytes(b"")
    with pytest.raises(ReplayError, match=r"not a readable MCAP file \(.+\)"):
        read_run(empty)


def test_a_proxy_says_what_it_serves_and_that_it_stopped(cache_dir: Path) -> None:
    port = free_port()
    proxy = mansoc("proxy", "arm", "--listen", f"tcp/127.0.0.1:{port}", cache=cache_dir)
    assert proxy.stderr is not None
    first = proxy.stderr.readline()
    assert "mansoc proxy arm: serving" in first
    assert f"tcp/127.0.0.1:{port}" in first
    proxy.send_signal(signal.SIGINT)
    _, rest = proxy.communicate(timeout=20)
    assert proxy.returncode == 0, rest
    assert "mansoc proxy arm: stopped" in rest
    assert "Traceback" not in rest


def test_the_result_table_shows_the_state_the_run_ended_in() -> None:
    """After actuation, the contacts and fingers the run ended with, not the planned ones."""
    from mansoc.io.console import print_summary

    planned = {"name": "c1", "finger": "index", "u": 0.0, "v": 0.0}
    turned = {"name": "c1", "finger": "index", "u": 1.0, "v": 0.01}
    finger = {"name": "index", "reachable": True, "index": 1e-4}
    summary = {
        "name": "x",
        "status": "completed",
        "reason": "rotated",
        "iterations": 2,
        "error_initial": 0.1,
        "error_final": 0.0,
        "rank_final": 6,
        "epsilon_final": 0.1,
        "wall_s": 1.0,
        "conditioning_s": 0.1,
        "contacts": [planned],
        "fingers": [finger],
        "actuation": {
            "motion": "rotate",
            "angle_deg": 90.0,
            "target_deg": 90.0,
            "preemptions": 1,
            "replacements": [{"finger": "index"}],
            "final": {"contacts": {"contacts": [turned]}, "fingers": {"fingers": [finger]}},
        },
    }
    console = Console(record=True, width=160)
    print_summary(summary, {}, console)
    text = console.export_text()
    assert "u 57.30°" in text  # 1 rad, after the turn
    assert "u 0.00°" not in text
    assert "(after actuation)" in text
    assert "None" not in text
