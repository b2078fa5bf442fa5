"""RUN/run.log (sphysics_rough.run_log): every console line a run prints, stdout and stderr, also
in the run folder; a resumed run appends after a separator; a progress bar redrawn with carriage
returns is its final line; a refused run leaves the folder's log alone."""
from __future__ import annotations

import os

import pytest

from sphysics_rough import case, run_log


def _console_lines(text: str) -> list[str]:
    return [run_log.final_text(line) for line in text.split("\n") if run_log.final_text(line)]


def test_a_progress_bar_is_logged_as_its_final_line_and_early_lines_are_kept(tmp_path):
    log = run_log.RunLog()
    log.feed("stdout", "before the folder\n")
    log.feed("stderr", "\rrun:   0%|   | t=0.0\rrun:  50%|#  | t=0.5")
    log.feed("stderr", "\x1b[A\rrun: 100%|###| t=1.0\n")
    log.feed("stdout", "partial ")
    path = log.open(tmp_path, resumed=False, command="sphysics-rough run x")
    log.feed("stdout", "line\nafter\n")
    log.feed("stderr", "\rbar 10%\rbar 90%")   # (a bar the run left unfinished)
    log.close()
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# sphysics-rough run x (sphysics_rough ")
    assert lines[1:] == ["before the folder", "run: 100%|###| t=1.0", "partial line", "after", "bar 90%"]
    assert not [p for p in tmp_path.iterdir() if p.name != run_log.LOG_NAME]   # (no temporary left)


def test_a_resumed_log_appends_after_a_separator_and_a_new_one_starts_afresh(tmp_path):
    for resumed, word in ((False, "first"), (True, "second"), (True, "third")):
        log = run_log.RunLog()
        log.open(tmp_path, resumed=resumed, command=f"cmd {word}")
        log.feed("stdout", f"{word} run\n")
        log.close()
    lines = (tmp_path / run_log.LOG_NAME).read_text().splitlines()
    assert lines[1] == "first run" and lines[2].startswith("---- resumed ") and "cmd second" in lines[2]
    assert lines[3] == "second run" and lines[4].startswith("---- resumed ") and lines[5] == "third run"
    log = run_log.RunLog()
    log.open(tmp_path, resumed=False, command="cmd again")   # (--overwrite: a new run, a new log)
    log.close()
    again = (tmp_path / run_log.LOG_NAME).read_text().splitlines()
    assert len(again) == 1 and again[0].startswith("# cmd again (sphysics_rough ")


def test_lines_are_appended_whole(tmp_path):
    """Each line is one O_APPEND write: two logs appending to one file interleave lines, not bytes."""
    logs = [run_log.RunLog(), run_log.RunLog()]
    (tmp_path / run_log.LOG_NAME).write_text("")
    for log in logs:
        log.open(tmp_path, resumed=True, command="cmd")
    for i in range(200):
        for k, log in enumerate(logs):
            log.feed("stdout", f"log {k} line {i} " + "x" * 50 + "\n")
    for log in logs:
        log.close()
    lines = (tmp_path / run_log.LOG_NAME).read_text().splitlines()
    body = [line for line in lines if not line.startswith("----")]
    assert len(body) == 400 and all(line.endswith("x" * 50) and line.startswith("log ") for line in body)


def test_a_run_logs_every_console_line_and_a_resume_appends(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    out = tmp_path / "sw"
    assert case.main(["still_water", "--quick", "--until", "0.02", "--out", str(out)]) == 0
    console = capsys.readouterr()
    logged = (out / run_log.LOG_NAME).read_text().splitlines()
    assert logged[0].startswith("# python -m sphysics_rough.case still_water --quick --until 0.02 --out ")
    shown = _console_lines(console.out) + _console_lines(console.err)
    assert sorted(logged[1:]) == sorted(shown)                  # every line, and only those
    assert any("100%" in line for line in logged) and not any("\r" in line for line in logged)
    assert any(line.startswith("done: t = ") for line in logged)
    # refused (the folder holds a run): the log is left as it was
    before = (out / run_log.LOG_NAME).read_bytes()
    assert case.main(["still_water", "--quick", "--until", "0.02", "--out", str(out)]) == 2
    assert "already holds" in capsys.readouterr().err and (out / run_log.LOG_NAME).read_bytes() == before
    # resumed: appended after one separator line
    assert case.main(["--resume", str(out), "--until", "0.04", "--no-progress"]) == 0
    console = capsys.readouterr()
    after = (out / run_log.LOG_NAME).read_text().splitlines()
    assert after[:len(logged)] == logged and after[len(logged)].startswith("---- resumed ")
    assert sorted(after[len(logged) + 1:]) == sorted(_console_lines(console.out) + _console_lines(console.err))
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]


@pytest.mark.parametrize("argv", [["--list"], ["no_such_case"]])
def test_a_command_that_runs_nothing_writes_no_log(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    case.main(argv)
    assert not list(tmp_path.rglob(run_log.LOG_NAME))
