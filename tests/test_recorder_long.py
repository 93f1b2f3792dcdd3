"""Sessions of any length and crashes at any moment: the recorder's promise
("loses nothing, and a crash loses at most the last tick") checked row by row
against the numbers that were recorded."""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import openpyxl
import pytest

from uuvctl.log.journal import JOURNAL_SUFFIX
from uuvctl.log.recorder import N_NUMERIC, Recorder

SHEET_ROWS = 1_048_576  # an .xlsx sheet's rows (Office Open XML / Excel limit), the header included
BASE = [0.0] * N_NUMERIC


def numbered(i):
    """Row i: wall_time carries the number."""
    values = list(BASE)
    values[0] = float(i)
    values[1] = i * 1e-3
    return values


def sheet_first_cells(workbook):
    """The first cell of every data row of a workbook's sheet, read from the
    sheet's XML as stored in the zip (openpyxl would take minutes for a
    million rows). Rows must be numbered 2, 3, ... in order."""
    pattern = re.compile(rb'<row r="(\d+)"[^>]*>\s*<c(?: [^>]*)?>\s*<v>([^<]*)</v>')
    values, expect_row, tail = [], 2, b""
    with zipfile.ZipFile(workbook) as z, z.open("xl/worksheets/sheet1.xml") as fh:
        while True:
            chunk = fh.read(1 << 22)
            data = tail + chunk
            cut = data.rfind(b"</row>") + len(b"</row>") if chunk else len(data)
            for m in pattern.finditer(data, 0, cut):
                r = int(m.group(1))
                if r == 1:
                    continue  # the header
                assert r == expect_row, (workbook, r, expect_row)
                expect_row += 1
                values.append(float(m.group(2)))
            tail = data[cut:]
            if not chunk:
                return values


@pytest.mark.slow
def test_more_rows_than_a_sheet_holds_are_all_in_the_workbooks(tmp_path):
    n = SHEET_ROWS + 1000
    rec = Recorder(tmp_path, {}, report=pytest.fail, session="long")
    for i in range(n):
        rec.record(numbered(i), "attitude", (False,) * 6, ())
    t0 = time.monotonic()
    workbooks = rec.close(timeout=600)
    print(f"{n} rows; close took {time.monotonic() - t0:.1f} s (the builder's lag included)")
    assert [p.name for p in workbooks] == ["session.xlsx", "session_2.xlsx"]
    assert not (tmp_path / "long" / f"session{JOURNAL_SUFFIX}").exists()  # deleted only once all were there
    first = sheet_first_cells(workbooks[0])
    assert len(first) == SHEET_ROWS - 1  # full: the header and 1,048,575 rows
    rest = sheet_first_cells(workbooks[1])
    assert first + rest == [float(i) for i in range(n)]  # in order, none missing, none doubled
    # A real reader agrees on the second workbook, header and cells.
    ws = openpyxl.load_workbook(workbooks[1], read_only=True).active
    rows = list(ws.iter_rows(values_only=True))
    assert rows[0][0] == "wall_time [s (Unix)]" and [r[0] for r in rows[1:]] == rest


CHILD = textwrap.dedent("""
    import sys, time
    from uuvctl.log.recorder import Recorder, N_NUMERIC
    rec = Recorder(sys.argv[1], {}, session="s")
    journal = next(iter(rec.builds))
    print("builder", rec.builds[journal].proc.pid, flush=True)
    n, pause = int(sys.argv[2]), float(sys.argv[3])
    for i in range(n):
        rec.record([float(i)] + [0.0] * (N_NUMERIC - 1), "attitude", (False,) * 6, (0.5,))
        print(i, flush=True)
        if pause:
            time.sleep(pause)
    rec.close()
    print("closed", flush=True)
""")


def start_child(logdir, rows, pause=0.0):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(logdir), str(rows), str(pause)],
                            stdout=subprocess.PIPE, text=True)
    first = proc.stdout.readline().split()
    assert first[0] == "builder", first
    return proc, int(first[1])


def read_until(proc, last):
    """Lines of the child until row ``last`` was recorded; returns it."""
    for line in proc.stdout:
        if line.strip() == str(last):
            return last
    raise AssertionError("the child stopped early")


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not reaped yet) is not alive
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except OSError:
        return False


def wait_gone(pid, timeout=60.0):
    end = time.monotonic() + timeout
    while alive(pid):
        assert time.monotonic() < end, f"process {pid} still running"
        time.sleep(0.05)


def session_rows(session_dir):
    numbers = []
    for p in sorted(session_dir.glob("session*.xlsx"), key=lambda p: (len(p.name), p.name)):
        numbers += sheet_first_cells(p)
    return numbers


def kill9(proc, last):
    """kill -9 the child; returns the last row it said it had recorded (the
    pipe holds what it printed after the row the test read)."""
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    for line in proc.stdout:
        if line.strip().isdigit():
            last = int(line)
    proc.stdout.close()
    return last


def test_kill_9_of_the_recorder_loses_at_most_the_last_tick(tmp_path):
    proc, builder_pid = start_child(tmp_path, 10**9, pause=0.0005)
    last = kill9(proc, read_until(proc, 3000))
    wait_gone(builder_pid)  # it saw the recorder's lock go and finished the workbook on its own
    rows = session_rows(tmp_path / "s")
    assert rows == [float(i) for i in range(len(rows))]
    assert last + 1 <= len(rows) <= last + 2  # the printed row is in; at most the one being written after it
    assert not (tmp_path / "s" / f"session{JOURNAL_SUFFIX}").exists()


def test_kill_9_of_the_builder_mid_build_is_mended_before_the_close(tmp_path):
    proc, builder_pid = start_child(tmp_path, 6000)
    read_until(proc, 2000)
    os.kill(builder_pid, signal.SIGKILL)  # mid-build: its workbook is half written
    out = proc.stdout.read()
    assert proc.wait() == 0 and out.rstrip().endswith("closed")
    assert session_rows(tmp_path / "s") == [float(i) for i in range(6000)]


def test_kill_9_of_both_mid_build_and_a_restart_recovers_every_row(tmp_path):
    proc, builder_pid = start_child(tmp_path, 10**9)
    last = read_until(proc, 5000)
    os.kill(builder_pid, signal.SIGKILL)
    last = kill9(proc, last)
    wait_gone(builder_pid)
    journal = tmp_path / "s" / f"session{JOURNAL_SUFFIX}"
    assert journal.exists()
    messages = []
    Recorder(tmp_path, {}, report=messages.append, session="next").close()  # the restart
    assert any(f"recovering {journal}" in m for m in messages), messages
    rows = session_rows(tmp_path / "s")
    assert rows == [float(i) for i in range(len(rows))] and last + 1 <= len(rows) <= last + 2
    assert not journal.exists()
