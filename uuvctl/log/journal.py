"""The journal: the recording's append-only CSV, its format, and the files
that sit beside it.

The recorder (:mod:`uuvctl.log.recorder`) writes a journal row by row; the
builder (:mod:`uuvctl.log.builder`) turns it into workbooks. Both take the
format from here, so neither depends on the other.

Beside ``<stem>.journal.csv``: its workbooks ``<stem>.xlsx``,
``<stem>_2.xlsx``, ...; the builder's lock ``<stem>.build.lock``; and
``<stem>.kept.json`` when a built journal is kept for a reason.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
from pathlib import Path
from typing import Iterable

import numpy as np

from uuvctl.core.teleop import DOF_NAMES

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
END_MARK = "#end,"  # the journal's last line on a clean close: "#end,<rows>"
HEADER = ",".join([c for c, _ in COLUMNS] + [AXES_FIELD])  # the journal's first line


def row_line(values: Iterable[float], mode: str, override: Iterable[bool], axes: Iterable[float]) -> str:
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
        new = not path.is_file()  # a device (a test's /dev/full) is never read back
        self._fh = open(path, "a", newline="")
        try:
            fcntl.flock(self._fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise OSError(f"{path} is in use by another recorder") from None
        self.rows = 0
        if new:
            self.write(HEADER + "\n")
        else:
            self.rows = self._resume()

    def _resume(self) -> int:
        """Go on with an existing journal (a session folder given again): drop
        a torn last line and an end line, so that what follows are whole rows
        and the end line at the close counts them all. Returns the rows there."""
        lines, end, last_end = 0, 0, None
        with open(self.path, "rb") as fh:
            for line in fh:
                if not line.endswith(b"\n"):
                    break  # torn
                if line.startswith(END_MARK.encode()):
                    last_end = end
                else:
                    lines += 1
                    last_end = None
                end += len(line)
        os.truncate(self.path, last_end if last_end is not None else end)
        return max(0, lines - 1)  # the header is not a row

    def write(self, line: str) -> None:
        self._fh.write(line)
        self._fh.flush()  # in the OS now: survives a crash of this process

    def add(self, line: str) -> None:
        self.write(line)
        self.rows += 1

    def end(self) -> None:
        """Close cleanly: the end line tells the builder the count to check."""
        try:
            self.write(f"{END_MARK}{self.rows}\n")
        finally:
            self.close()

    def close(self) -> None:
        try:
            self._fh.close()
        except OSError:  # the unwritten rest of a failed write: recording has stopped already
            pass


def iter_journal(path: Path):
    """Rows of a journal as typed values, one at a time (flat memory): numeric
    fields, the mode, the override flags and the list of axes. A torn last
    line (crash mid-write), the end line and foreign lines are skipped."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return
        width = len(header)
        for fields in reader:
            if len(fields) != width:
                continue  # torn, the end line, or foreign
            try:
                numeric = [float(v) for v in fields[:N_NUMERIC]]
                flags = [int(v) for v in fields[N_NUMERIC + 1:N_NUMERIC + 1 + len(DOF_NAMES)]]
                axes = [float(a) for a in fields[-1].split(";")] if fields[-1] else []
            except ValueError:
                continue
            yield numeric + [fields[N_NUMERIC]] + flags + [axes]


def stem_of(journal: Path) -> str:
    return journal.name[: -len(JOURNAL_SUFFIX)]


def workbook_path(journal: Path, n: int) -> Path:
    """The n-th workbook (1-based) of a journal: session.xlsx, session_2.xlsx, ..."""
    stem = stem_of(journal)
    return journal.with_name(f"{stem}.xlsx" if n == 1 else f"{stem}_{n}.xlsx")


def lock_path(journal: Path) -> Path:
    return journal.with_name(f"{stem_of(journal)}.build.lock")


def kept_path(journal: Path) -> Path:
    return journal.with_name(f"{stem_of(journal)}.kept.json")


def _identity(journal: Path) -> dict:
    st = os.stat(journal)
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def is_kept(journal: Path) -> bool:
    """The journal was built and kept for a reason, and has not changed since."""
    try:
        doc = json.loads(kept_path(journal).read_text())
        return {k: doc.get(k) for k in ("size", "mtime_ns")} == _identity(journal)
    except (OSError, ValueError, AttributeError):
        return False


def mark_kept(journal: Path, message: str) -> None:
    try:
        kept_path(journal).write_text(json.dumps({**_identity(journal), "message": message}) + "\n")
    except OSError:
        pass  # no room for the marker: the next start builds it again, and says so again
