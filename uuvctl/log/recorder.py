"""Crash-safe recording of the control loop (thesis 3.1.4, table 3.1).

Every tick is one row. Rows go first to an append-only journal (CSV) that is
flushed on every tick, so a crash or ``kill -9`` loses at most the row being
written. The journal is the truth; the workbooks (real Office Open XML) are
built from it while the session runs, by a builder process per journal
(:mod:`uuvctl.log.builder`) that follows it, so closing a session of any length
only finishes the last workbook. A sheet holds 1,048,576 rows: a longer
session goes on in numbered workbooks (``session.xlsx``, ``session_2.xlsx``,
...). The builder checks that every journal line is a workbook row, and that
their number is the recorder's (written in the journal's end line), before it
deletes the journal; otherwise the journal stays and the report says why.
On start, :func:`recover` builds the journals that crashes or full disks left.

Layout under ``directory/<session timestamp>/``:
``session.xlsx`` (the whole session, and ``session_<n>.xlsx`` past a sheet),
``interval_<k>.xlsx`` (one per B press pair), ``session.meta.json`` (the
parameters, for ``uuvctl compare``).

A write error of the journal (full disk, unwritable directory) is reported
once through the ``report`` callback and recording stops; the caller keeps
controlling.
"""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from uuvctl.log.journal import COLUMNS, JOURNAL_SUFFIX, N_NUMERIC, Journal, is_kept, lock_path, row_line

__all__ = ["COLUMNS", "N_NUMERIC", "Recorder", "orphans", "recover"]  # COLUMNS, N_NUMERIC: the public names

CHECK_EVERY = 256  # rows between looks at the builder processes
CLOSE_WAIT = 30.0  # s a close waits for a builder before leaving it to finish in the background


def _locked(path: Path) -> bool:
    """Someone holds ``path`` locked (a live recorder or builder). A missing
    file is not locked."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except OSError:
        return True
    finally:
        os.close(fd)  # also drops the probe's lock


class Build:
    """A builder process (:mod:`uuvctl.log.builder`) for one journal."""

    def __init__(self, journal: Path):
        self.journal = journal
        self.result: dict | None = None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uuvctl.log.builder", str(journal)],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True,
            start_new_session=True)  # a Ctrl-C for the controller must not cut the build short

    def poll(self) -> dict | None:
        """The builder's result once it has exited, else None."""
        if self.result is None and self.proc.poll() is not None:
            self._collect()
        return self.result

    def wait(self, timeout: float | None = None) -> dict | None:
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None
        self._collect()
        return self.result

    def _collect(self) -> None:
        out = self.proc.stdout.read() if self.proc.stdout else ""
        if self.proc.stdout:
            self.proc.stdout.close()
        try:
            self.result = json.loads(out.strip().splitlines()[-1])
        except (IndexError, ValueError):
            # Killed, or died without a word: nothing is lost, the journal stays.
            self.result = {"status": "died", "journal": str(self.journal), "workbooks": [],
                           "message": f"the workbook builder of {self.journal} stopped (exit code "
                                      f"{self.proc.returncode}); the journal is kept"}


def orphans(directory: Path) -> list[Path]:
    """Journals under ``directory`` that nobody writes or builds: left by a
    crash, a killed builder or a full disk (not those already built and
    kept for a reason, unchanged since)."""
    if not directory.is_dir():
        return []
    return [j for j in sorted(directory.glob(f"*/*{JOURNAL_SUFFIX}"))
            if j.is_file() and not _locked(j) and not _locked(lock_path(j))  # regular files only
            and not is_kept(j)]  # built and kept for a reason: said once, not at every start


def recover(directory: Path, timeout: float | None = None) -> list[Path]:
    """Build the workbooks of every orphaned journal under ``directory`` and
    return them. Journals a running recorder or builder holds are left alone."""
    builds = [Build(j) for j in orphans(Path(directory))]
    built = []
    for b in builds:
        res = b.wait(timeout)
        if res is not None and res["status"] == "ok":
            built += [Path(p) for p in res["workbooks"]]
    return built


class Recorder:
    """Session and interval logs of one controller run. Each journal has its
    builder process from its first row on; :meth:`close` ends the journals
    and waits for their builders, which by then only finish the last
    workbook."""

    def __init__(self, directory: str | Path, meta: dict, report: Callable[[str], None] = print,
                 session: str | None = None):
        self.report = report
        self.failed: str | None = None
        self.interval: Journal | None = None
        self.n_intervals = 0
        self.rows = 0
        self.builds: dict[Path, Build] = {}  # journal -> its builder, until its result is reported
        self.written: list[Path] = []  # workbooks finished so far
        self.directory = Path(directory).expanduser()
        try:
            for journal in orphans(self.directory):
                if session and journal.parent == self.directory / session:
                    continue  # the session goes on in this journal
                report(f"recovering {journal} (left by an earlier run) in the background")
                self.builds[journal] = Build(journal)
            self.session_dir = self._new_session_dir(session)
            (self.session_dir / "session.meta.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
            self.session = self._open(self.session_dir / f"session{JOURNAL_SUFFIX}")
        except OSError as exc:
            self._fail(exc)

    def _open(self, path: Path) -> Journal:
        journal = Journal(path)
        self.builds[path] = Build(path)
        return journal

    def _new_session_dir(self, session: str | None) -> Path:
        if session:
            path = self.directory / session
            path.mkdir(parents=True, exist_ok=True)
            return path
        # Timestamp and pid, and a counter: controllers started in the same
        # second, in one process or several, each get their own folder.
        base = time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}"
        self.directory.mkdir(parents=True, exist_ok=True)
        for n in range(1, 1000):
            path = self.directory / (base if n == 1 else f"{base}-{n}")
            try:
                path.mkdir()
                return path
            except FileExistsError:
                continue
        raise OSError(f"no free session folder name under {self.directory}")

    @property
    def active(self) -> bool:
        return self.failed is None

    def _fail(self, exc: OSError) -> None:
        if self.failed is None:
            self.failed = str(exc)
            self.report(f"logging stopped: {exc}; the controller keeps running")

    def record(self, values, mode: str, override, axes) -> None:
        """One tick: the numeric fields in :data:`COLUMNS` order up to ``mode``."""
        if self.failed is not None:
            return
        line = row_line(values, mode, override, axes)
        try:
            self.session.add(line)
            if self.interval is not None:
                self.interval.add(line)
            self.rows += 1
        except OSError as exc:
            self._fail(exc)
            return
        if self.rows % CHECK_EVERY == 0:
            self.check_builds()

    def check_builds(self) -> None:
        """Report the builders that have finished; start again the builder of
        a journal still being written whose builder died (it starts over from
        the journal's first line, so nothing is lost)."""
        live = {j.path for j in (getattr(self, "session", None), self.interval) if j is not None and self.failed is None}
        for path, build in list(self.builds.items()):
            res = build.poll()
            if res is None:
                continue
            if res["status"] == "died" and path in live:
                self.report(f"{res['message']}; starting it again")
                self.builds[path] = Build(path)
                continue
            del self.builds[path]
            self._outcome(res)

    def _outcome(self, res: dict) -> None:
        if res["status"] == "ok":
            self.written += [Path(p) for p in res["workbooks"]]
        elif res["status"] != "busy":
            self.report(res["message"])

    def toggle_interval(self) -> Path | None:
        """B: start an interval, or end the open one. Returns the interval's
        (first) workbook, which its builder finishes in the background."""
        if self.failed is not None:
            return None
        try:
            if self.interval is None:
                self.n_intervals += 1
                self.interval = self._open(self.session_dir / f"interval_{self.n_intervals}{JOURNAL_SUFFIX}")
                return None
            journal, self.interval = self.interval, None
            journal.end()
            return self.session_dir / f"interval_{self.n_intervals}.xlsx"
        except OSError as exc:
            self._fail(exc)
            return None

    def close(self, timeout: float = CLOSE_WAIT) -> list[Path]:
        """End the open interval and the session and wait for their builders
        (at most ``timeout`` s each; one still running then finishes on its
        own). Returns the session's workbooks."""
        for journal in (self.interval, getattr(self, "session", None)):
            if journal is None:
                continue
            if self.failed is None:
                try:
                    journal.end()
                except OSError as exc:
                    self._fail(exc)
            else:
                journal.close()
        self.interval = None
        for path, build in list(self.builds.items()):
            res = build.wait(timeout)
            if res is not None and res["status"] == "died":
                # Killed before a check saw it (on a busy machine a SIGKILL
                # can land after the last rows): build the ended journal again.
                self.report(f"{res['message']}; starting it again")
                build = self.builds[path] = Build(path)
                res = build.wait(timeout)
            if res is None:
                self.report(f"{path}: its workbooks are still being built; they will be finished in the background")
                continue
            del self.builds[path]
            self._outcome(res)
        self.failed = self.failed or "closed"
        return [p for p in self.written if p.parent == self.session_dir and p.name.startswith("session")]
