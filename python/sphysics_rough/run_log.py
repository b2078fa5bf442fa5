"""RUN/run.log: every console line of a run (what the runner prints on stdout and stderr: the
estimates, the progress, warnings, errors, the summary), also in the run folder.

The lines are collected from the start of the command; those printed before the run folder is
known (and locked) are kept in memory and written when it is. A new run writes the log afresh
(its first lines into a temporary file, renamed into place: a reader never sees a partial one); a
resumed run appends to it after a separator line. Each line is one ``write`` to a file opened
for appending (O_APPEND), so lines are never torn or interleaved. A progress bar redrawn with
carriage returns is logged as its final state only, one line (and without terminal escapes).
What the Fortran core itself might print (it prints nothing; it returns its messages) and
output of other processes are not captured.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import os
import re
import sys
from pathlib import Path

LOG_NAME = "run.log"
_ESCAPES = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def final_text(line: str) -> str:
    """A console line as a terminal last showed it: the text after its last carriage return (a
    redrawn progress bar: its final state), terminal escapes removed."""
    parts = [p for p in _ESCAPES.sub("", line).split("\r") if p.strip()]
    return parts[-1].rstrip() if parts else ""


class RunLog:
    """The console lines of one command, for its run folder's log."""

    def __init__(self) -> None:
        self._pending = {"stdout": "", "stderr": ""}
        self._held: list[str] = []
        self._fd: int | None = None
        self.path: Path | None = None

    def feed(self, stream: str, text: str) -> None:
        """Text written to ``stream`` ("stdout" or "stderr"): its complete lines are logged."""
        *lines, rest = (self._pending[stream] + text).split("\n")
        self._pending[stream] = rest
        for line in lines:
            shown = final_text(line)
            if shown or not line:
                self._emit(shown)

    def _emit(self, line: str) -> None:
        if self._fd == -1:
            return
        if self._fd is None:
            self._held.append(line)
        else:
            try:
                os.write(self._fd, (line + "\n").encode("utf-8", "replace"))
            except OSError:   # (a full disk: the log stops there, the run and its console go on)
                os.close(self._fd)
                self._fd = -1


    def open(self, run_dir: Path, *, resumed: bool, command: str) -> Path:
        """Starts writing to RUN/run.log: afresh for a new run, appended after a separator line
        for a resumed one; the lines held so far go first."""
        from .version import __version__, commit
        path = Path(run_dir) / LOG_NAME
        stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        code = f"sphysics_rough {__version__} {commit() or ''}".rstrip()
        head = (f"---- resumed {stamp}: {command} ({code}) ----" if resumed else
                f"# {command} ({code}), started {stamp}")
        text = "".join(line + "\n" for line in [head, *self._held])
        if resumed and path.is_file():
            fd = os.open(path, os.O_WRONLY | os.O_APPEND)
            os.write(fd, text.encode("utf-8", "replace"))
        else:
            tmp = path.with_name(f".{LOG_NAME}.{os.getpid()}.tmp")
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, path)
            fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        self._fd, self._held, self.path = fd, [], path
        return path

    def close(self) -> None:
        """Logs what is left of unfinished lines (a progress bar's last state) and closes."""
        for stream in ("stdout", "stderr"):
            rest, self._pending[stream] = self._pending[stream], ""
            if final_text(rest):
                self._emit(final_text(rest))
        if self._fd is not None and self._fd != -1:
            os.close(self._fd)
        self._fd = None


class _Tee:
    """A text stream that writes through to the console stream and feeds the log."""

    def __init__(self, stream, log: RunLog, name: str) -> None:
        self._stream, self._log, self._name = stream, log, name

    def write(self, text: str) -> int:
        self._stream.write(text)
        self._log.feed(self._name, text)
        return len(text)

    def writelines(self, lines) -> None:
        for line in lines:
            self.write(line)

    def __getattr__(self, name):   # flush, isatty, fileno, encoding ... of the console stream
        return getattr(self._stream, name)


@contextlib.contextmanager
def capture():
    """sys.stdout and sys.stderr also feed a RunLog (yielded) until the block ends; ``open`` it
    once the run folder is known, or its lines are dropped (a refused run writes no log)."""
    log = RunLog()
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Tee(out, log, "stdout"), _Tee(err, log, "stderr")
    try:
        yield log
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        sys.stdout, sys.stderr = out, err
        try:
            log.close()
        except OSError:   # (a full disk or a removed folder: the console had every line)
            pass
