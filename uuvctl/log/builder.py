"""The workbook builder: turns one journal into its workbooks while the
session runs, in a process of its own (``python -m uuvctl.log.builder
JOURNAL``), so the control loop pays nothing for it.

It follows the journal as the recorder appends to it, streams each row into
the open workbook (:class:`~uuvctl.log.xlsx_stream.XlsxStream`) and goes on in
a numbered workbook when a sheet is full: ``session.xlsx``, ``session_2.xlsx``,
... The journal is finished when the recorder writes its end line (with its
row count) or when its writer's lock is gone (the recorder crashed). Then the
last workbook is closed and the counts are checked: every complete line of
the journal must be a row of a workbook, and the row count must equal the
recorder's. Only then is the journal deleted; otherwise it is kept, and the
result says why. A write error (a full disk) removes the unfinished workbook
and keeps the journal for the next start's recovery.

A journal kept for a reason (malformed lines, counts that differ) gets
``<stem>.kept.json`` beside it, with the reason and the journal's size and
time: its good rows are in the workbooks already, and :func:`uuvctl.log.journal.is_kept` tells
the next start not to build it, and warn about it, again.

The builder holds ``<stem>.build.lock``; a second builder of the same journal
(a recovery racing a restart) sees it and leaves. Killed, it loses nothing: the
journal is still there and a new builder starts over from its first line.
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import re
import stat
import sys
import time
import zipfile
from pathlib import Path

from uuvctl.log.journal import COLUMNS, END_MARK, HEADER, N_NUMERIC, lock_path, mark_kept, workbook_path
from uuvctl.log.xlsx_stream import XlsxStream, number_cells, text_cell

WIDTH = len(COLUMNS) + 1  # fields of a journal line: the columns and the axes
LOOKAHEAD = 4096  # rows held before a workbook's header is fixed: its axis columns are the widest seen
POLL = 0.02  # s between looks at a journal that has not grown
CHUNK = 1 << 20
MAX_LINE = 1 << 20  # bytes: a longer "line" is not a journal's


class BuildBusy(RuntimeError):
    """Another builder holds this journal."""


@dataclasses.dataclass
class BuildResult:
    status: str  # "ok" (journal deleted), "kept" (counts differ), "failed" (write error)
    journal: str
    workbooks: list[str]
    rows: int  # rows written to workbooks
    lines: int  # complete data lines read from the journal
    expected: int | None  # the recorder's count from the end line (None after a crash)
    message: str = ""

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))


_PLAIN = re.compile(r"[-+0-9.enaif,;]*")  # the characters of repr(float) texts and their separators


def _numbers(texts: list[str], joined: str, sep: str) -> str:
    """The cells of numbers (ValueError if one is not a number): as written
    when they are plain repr(float) texts, else normalised (float() also
    takes "1_0" or " 1", which a sheet must not hold)."""
    values = list(map(float, texts))  # the check, at C speed
    if _PLAIN.fullmatch(joined) is None:
        joined = sep.join(map(repr, values))
    return number_cells(joined, sep)


def parse_line(line: str) -> tuple[str, int]:
    """A journal line as (its cells' XML, number of axes). ValueError for a
    line that is not a journal row."""
    fields = line.split(",")
    if len(fields) != WIDTH:
        raise ValueError("wrong number of fields")
    flags = fields[N_NUMERIC + 1:-1]
    if any(f != "0" and f != "1" for f in flags):
        raise ValueError("override flags must be 0 or 1")
    numeric = fields[:N_NUMERIC]
    xml = (_numbers(numeric, ",".join(numeric), ",") + text_cell(fields[N_NUMERIC])
           + number_cells(",".join(flags)))
    axes = fields[-1]
    if not axes:
        return xml, 0
    return xml + _numbers(axes.split(";"), axes, ";"), axes.count(";") + 1


class _Workbooks:
    """The numbered workbooks of one journal, written one after the other."""

    def __init__(self, journal: Path, max_rows: int | None):
        self.journal = journal
        self.max_rows = max_rows
        self.done: list[Path] = []
        self.current: XlsxStream | None = None
        self.n_axes = 0
        self.rows = 0

    def _open(self, n_axes: int) -> None:
        n = len(self.done) + 1
        header = [f"{c} [{u}]" for c, u in COLUMNS] + [f"axis_{i} [-]" for i in range(n_axes)]
        tmp = workbook_path(self.journal, n).with_suffix(".xlsx.tmp")
        self.current = XlsxStream(tmp, header)
        self.n_axes = n_axes

    def finish_current(self) -> None:
        if self.current is None:
            return
        wb, self.current = self.current, None
        wb.close()
        target = workbook_path(self.journal, len(self.done) + 1)
        os.replace(wb.path, target)
        self.done.append(target)

    def write(self, rows: list) -> None:
        """Rows (cells, n_axes) in order. A row with more axes than the open
        workbook's header, or a full sheet, goes on in the next workbook."""
        i = 0
        while i < len(rows):
            if self.current is None:
                window = rows[i:i + LOOKAHEAD]
                self._open(max(n for _, n in window))
            cells, n_axes = rows[i]
            wb = self.current
            full = wb.full or (self.max_rows is not None and wb.rows >= self.max_rows)
            if full or n_axes > self.n_axes:
                self.finish_current()
                continue
            wb.add_row(cells)
            self.rows += 1
            i += 1

    def write_empty(self) -> None:
        self._open(0)

    def abort(self) -> None:
        if self.current is not None:
            self.current.abort()
            self.current = None


def _writer_gone(fh) -> bool:
    """The recorder's exclusive lock on the journal is released (closed, or
    its process died): nothing more will be appended."""
    try:
        fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


def build(journal: str | Path, max_rows: int | None = None, poll: float = POLL) -> BuildResult:
    """Build the workbooks of ``journal``, following it until it is finished
    (see the module docstring). ``max_rows`` caps the rows of a workbook below
    the sheet limit. Raises :class:`BuildBusy` if another builder has it."""
    journal = Path(journal)
    lock = open(lock_path(journal), "a")
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise BuildBusy(f"{journal} is being built by another process") from None
        res = _build_locked(journal, max_rows, poll)
        lock_path(journal).unlink(missing_ok=True)  # while held: a waiting builder finds no journal
        return res
    finally:
        lock.close()


def _build_locked(journal: Path, max_rows: int | None, poll: float) -> BuildResult:
    books = _Workbooks(journal, max_rows)
    lines = 0
    n = 0  # line number in the journal (the header is line 1)
    bad: list[tuple[int, str]] = []  # malformed lines: (number, why)
    expected = None
    header_seen = False
    pending: list = []
    rest = b""

    def result(status: str, message: str = "") -> BuildResult:
        return BuildResult(status, str(journal), [str(p) for p in books.done], books.rows, lines, expected, message)

    try:
        if not stat.S_ISREG(os.stat(journal).st_mode):  # never follow a device or a pipe
            return result("kept", f"{journal}: not a regular file")
        with open(journal, "rb") as fh:
            final = False
            while True:
                if not final:
                    final = _writer_gone(fh)  # checked before reading: what follows is all there is
                chunk = fh.read(CHUNK)
                if chunk:
                    *complete, rest = (rest + chunk).split(b"\n")
                    if len(rest) > MAX_LINE:
                        bad.append((n + len(complete) + 1, f"a line longer than {MAX_LINE} bytes"))
                        rest = b""
                    for raw in complete:
                        n += 1
                        line = raw.decode("utf-8", "replace")
                        if not header_seen:
                            if line != HEADER:
                                return result("kept", f"{journal}: not a uuvctl journal (unexpected header)")
                            header_seen = True
                            continue
                        if line.startswith(END_MARK):
                            count = line[len(END_MARK):]
                            if count.isascii() and count.isdigit():
                                expected = int(count)
                            else:
                                bad.append((n, f"an end line without a row count ({line[:40]!r})"))
                            final = True
                            continue
                        lines += 1
                        try:
                            pending.append(parse_line(line))
                        except ValueError as exc:
                            bad.append((n, str(exc)))
                    if pending and (books.current is not None or len(pending) >= LOOKAHEAD or final):
                        books.write(pending)
                        pending = []
                    continue  # read on while there is more
                if final:
                    break
                time.sleep(poll)
            books.write(pending)
            if header_seen and not books.done and books.current is None:
                books.write_empty()  # a session without rows still has its workbook
            books.finish_current()
    except OSError as exc:
        books.abort()
        return result("failed", f"cannot build the workbooks of {journal}: {exc}; the journal is kept")

    torn = " (a torn last line was dropped)" if rest else ""
    problems = []
    if bad:
        listed = "; ".join(f"line {k}: {why}" for k, why in bad[:5]) + ("; ..." if len(bad) > 5 else "")
        problems.append(f"{len(bad)} malformed line(s) were not written ({listed})")
    if expected is not None and expected != books.rows:
        problems.append(f"the recorder counted {expected} rows, the workbooks hold {books.rows}")
    for p in books.done:
        try:
            with zipfile.ZipFile(p) as z:
                z.getinfo("xl/worksheets/sheet1.xml")
        except (OSError, KeyError, ValueError) as exc:
            problems.append(f"{p} does not read back ({exc})")
    if problems:
        message = f"{journal} kept: " + "; ".join(problems) + " (its good rows are in the workbooks)"
        mark_kept(journal, message)
        return result("kept", message)
    journal.unlink()
    return result("ok", f"{books.rows} rows in {len(books.done)} workbook(s){torn}")


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m uuvctl.log.builder JOURNAL", file=sys.stderr)
        return 2
    journal = Path(args[0])
    try:
        res = build(journal)
    except BuildBusy as exc:
        res = BuildResult("busy", str(journal), [], 0, 0, None, str(exc))
    except OSError as exc:  # the lock file cannot be made (a full disk, a read-only folder)
        res = BuildResult("failed", str(journal), [], 0, 0, None, f"cannot build {journal}: {exc}")
    try:
        print(res.to_json(), flush=True)
    except OSError:  # nobody is listening any more (the recorder was killed): the files say it all
        pass
    return {"ok": 0, "busy": 0}.get(res.status, 1)


if __name__ == "__main__":
    sys.exit(main())
