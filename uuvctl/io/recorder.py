"""Crash-safe recording of the control loop (thesis 3.1.4, table 3.1).

Every tick is one row. Rows go first to an append-only journal (CSV) that is
flushed on every tick, so a crash or ``kill -9`` loses at most the row being
written. A workbook (real Office Open XML, via xlsxwriter) is built from the
journal when the interval or the session closes; it is written to a temporary
name and renamed, and only then is the journal removed. On start,
:func:`recover` turns journals left by a crash into their workbooks.

Layout under ``directory/<session timestamp>/``:
``session.xlsx`` (the whole session), ``interval_<n>.xlsx`` (one per B press
pair), ``session.meta.json`` (the parameters, for ``uuvctl compare``).

A write error (full disk, unwritable directory) is reported once through the
``report`` callback and recording stops; the caller keeps controlling.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import time
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ..core.teleop import DOF_NAMES

# (column, unit) of the fixed part of a row; joystick axes follow.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("wall_time", "s (Unix)"),
    ("ros_time", "s"),
    *((f"tau_{n}", u) for n, u in zip("XYZKMN", ("N", "N", "N", "N m", "N m", "N m"))),
    *((f"z_{i}", "m" if i <= 3 else "-") for i in range(1, 7)),
    *((f"q_{n}", "-") for n in ("eta", "e1", "e2", "e3")),
    *((f"qd_{n}", "-") for n in ("eta", "e1", "e2", "e3")),
    *((f"x_{n}", "m") for n in ("n", "e", "d")),
    *((f"xd_{n}", "m") for n in ("n", "e", "d")),
    *((f"nu_{n}", u) for n, u in zip(("u", "v", "w", "p", "q", "r"), ("m/s",) * 3 + ("rad/s",) * 3)),
    ("mode", "-"),
    *((f"override_{n}", "0/1") for n in DOF_NAMES),
)
N_NUMERIC = len(COLUMNS) - 1 - len(DOF_NAMES)  # everything before "mode"
JOURNAL_SUFFIX = ".journal.csv"
AXES_FIELD = "axes"  # journal field holding the joystick axes, ';'-separated


def _row_line(values: Iterable[float], mode: str, override: Iterable[bool], axes: Iterable[float]) -> str:
    """One journal line. Built by hand rather than with csv.writer: this runs on
    every control tick, and no field can hold a comma (mode names are fixed)."""
    numbers = ",".join(map(repr, np.asarray(values, dtype=float).tolist()))
    flags = ",".join("1" if o else "0" for o in override)
    return f"{numbers},{mode},{flags},{';'.join(map(repr, [float(a) for a in axes]))}\n"


class Journal:
    """One append-only CSV, flushed after every row, and locked while open so
    that :func:`recover` in another controller never takes a live journal."""

    def __init__(self, path: Path):
        self.path = path
        new = not path.exists()
        self._fh = open(path, "a", newline="")
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise OSError(f"{path} is in use by another recorder") from None
        if new:
            self.write(",".join([c for c, _ in COLUMNS] + [AXES_FIELD]) + "\n")

    def write(self, line: str) -> None:
        self._fh.write(line)
        self._fh.flush()  # in the OS now: survives a crash of this process

    def close(self) -> None:
        self._fh.close()


def read_journal(path: Path) -> tuple[list[list], int]:
    """Rows of a journal as typed values; a torn last line (crash mid-write)
    is dropped. Returns (rows, number of axes columns)."""
    rows, n_axes = [], 0
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return [], 0
        width = len(header)
        for fields in reader:
            if len(fields) != width:
                continue  # torn or foreign line
            try:
                numeric = [float(v) for v in fields[:N_NUMERIC]]
                flags = [int(v) for v in fields[N_NUMERIC + 1:N_NUMERIC + 1 + len(DOF_NAMES)]]
                axes = [float(a) for a in fields[-1].split(";")] if fields[-1] else []
            except ValueError:
                continue
            n_axes = max(n_axes, len(axes))
            rows.append(numeric + [fields[N_NUMERIC]] + flags + [axes])
    return rows, n_axes


def write_workbook(journal: Path, target: Path) -> int:
    """Build ``target`` (.xlsx) from a journal; returns the number of rows."""
    import xlsxwriter

    rows, n_axes = read_journal(journal)
    tmp = target.with_suffix(".xlsx.tmp")
    try:
        _write_rows(xlsxwriter.Workbook(str(tmp), {"constant_memory": True}), rows, n_axes)
    except xlsxwriter.exceptions.XlsxWriterException as exc:  # e.g. the file cannot be created
        raise OSError(f"cannot write {target}: {exc}") from None
    os.replace(tmp, target)
    return len(rows)


def _write_rows(wb, rows: list, n_axes: int) -> None:
    ws = wb.add_worksheet("log")
    bold = wb.add_format({"bold": True})
    header = [f"{c} [{u}]" for c, u in COLUMNS] + [f"axis_{i} [-]" for i in range(n_axes)]
    ws.write_row(0, 0, header, bold)
    ws.freeze_panes(1, 0)
    ws.set_column(0, len(header) - 1, 13)
    for r, row in enumerate(rows, start=1):
        axes = row[-1]
        ws.write_row(r, 0, [None if v != v else v for v in row[:-1]])  # NaN (unknown) -> blank cell
        if axes:
            ws.write_row(r, len(COLUMNS), axes)
    wb.close()


def recover(directory: Path) -> list[Path]:
    """Turn journals left by a crash under ``directory`` into workbooks.
    Journals that a running recorder holds (locked) are left alone."""
    built = []
    if not directory.is_dir():
        return built
    for journal in sorted(directory.glob(f"*/*{JOURNAL_SUFFIX}")):
        if not journal.is_file():  # only regular files: never read a device or a pipe
            continue
        target = journal.with_name(journal.name[: -len(JOURNAL_SUFFIX)] + ".xlsx")
        try:
            with open(journal, "a") as fh:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises if it is live
                write_workbook(journal, target)
                journal.unlink()
            built.append(target)
        except OSError:
            continue
    return built


class Recorder:
    """Session and interval logs of one controller run."""

    def __init__(self, directory: str | Path, meta: dict, report: Callable[[str], None] = print,
                 session: str | None = None):
        self.report = report
        self.failed: str | None = None
        self.interval: Journal | None = None
        self.n_intervals = 0
        self.rows = 0
        self.directory = Path(directory).expanduser()
        try:
            for wb in recover(self.directory):
                report(f"recovered {wb} from a journal left by an earlier run")
            self.session_dir = self._new_session_dir(session)
            (self.session_dir / "session.meta.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
            self.session = Journal(self.session_dir / f"session{JOURNAL_SUFFIX}")
        except OSError as exc:
            self._fail(exc)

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
        line = _row_line(values, mode, override, axes)
        try:
            self.session.write(line)
            if self.interval is not None:
                self.interval.write(line)
            self.rows += 1
        except OSError as exc:
            self._fail(exc)

    def toggle_interval(self) -> Path | None:
        """B: start an interval, or end the open one (returns its workbook)."""
        if self.failed is not None:
            return None
        try:
            if self.interval is None:
                self.n_intervals += 1
                self.interval = Journal(self.session_dir / f"interval_{self.n_intervals}{JOURNAL_SUFFIX}")
                return None
            return self._finish(self.interval, f"interval_{self.n_intervals}.xlsx", interval=True)
        except OSError as exc:
            self._fail(exc)
            return None

    def _finish(self, journal: Journal, name: str, interval: bool = False) -> Path:
        if interval:
            self.interval = None
        target = self.session_dir / name
        try:
            write_workbook(journal.path, target)  # still locked: no one else converts it meanwhile
            journal.path.unlink()
        finally:
            journal.close()
        return target

    def close(self) -> list[Path]:
        """End the open interval and the session; build their workbooks."""
        done = []
        if self.failed is not None:
            for journal in (self.interval, getattr(self, "session", None)):
                if journal is not None:
                    journal.close()
            self.interval = None
            return done
        try:
            if self.interval is not None:
                done.append(self._finish(self.interval, f"interval_{self.n_intervals}.xlsx", interval=True))
            done.append(self._finish(self.session, "session.xlsx"))
        except OSError as exc:
            self._fail(exc)
        self.failed = self.failed or "closed"
        return done
