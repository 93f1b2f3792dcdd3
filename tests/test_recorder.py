"""Crash-safe logging: journals, real .xlsx workbooks, recovery, disk errors."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import openpyxl
import pytest

from uuvctl.io.recorder import COLUMNS, JOURNAL_SUFFIX, Recorder, read_journal, recover

N_FIXED = len(COLUMNS)


def row(i):
    q = np.array([math.cos(0.01 * i), 0.0, 0.0, math.sin(0.01 * i)])
    return [1e9 + i, 0.025 * i, *([float(i)] * 6), *([0.1] * 6), *q, 1.0, 0.0, 0.0, 0.0, 1, 2, 3, 1, 2, 3, *([0.0] * 6)]


def test_session_and_interval_workbooks(tmp_path):
    messages = []
    rec = Recorder(tmp_path, {"gains.attitude": 20.0}, report=messages.append, session="s1")
    for i in range(10):
        if i in (3, 7):
            rec.toggle_interval()
        rec.record(row(i), "attitude", [False] * 5 + [i == 4], [0.5, -0.25] if i % 2 else [0.5, -0.25, 1.0])
    written = rec.close()
    assert [p.name for p in written] == ["session.xlsx"]
    d = tmp_path / "s1"
    assert sorted(p.name for p in d.iterdir()) == ["interval_1.xlsx", "session.meta.json", "session.xlsx"]
    wb = openpyxl.load_workbook(d / "session.xlsx")
    ws = wb.active
    assert ws.freeze_panes == "A2"
    header = [c.value for c in ws[1]]
    assert header[:3] == ["wall_time [s (Unix)]", "ros_time [s]", "tau_X [N]"]
    assert header[N_FIXED:] == ["axis_0 [-]", "axis_1 [-]", "axis_2 [-]"]  # as many as the pad sent
    values = list(ws.iter_rows(min_row=2, values_only=True))
    assert len(values) == 10
    assert all(isinstance(v, (int, float)) for v in values[0][:N_FIXED - 7])  # typed numbers, not text
    assert values[4][header.index("override_yaw [0/1]")] == 1
    assert values[1][N_FIXED + 2] is None and values[2][N_FIXED + 2] == 1.0
    interval = list(openpyxl.load_workbook(d / "interval_1.xlsx").active.iter_rows(min_row=2, values_only=True))
    assert [r[2] for r in interval] == [3.0, 4.0, 5.0, 6.0]  # rows 3..6: the ticks between the presses
    assert not messages


def test_torn_last_line_is_dropped_and_journals_are_recovered(tmp_path):
    rec = Recorder(tmp_path, {}, session="crashed")
    for i in range(5):
        rec.record(row(i), "attitude", [False] * 6, [])
    journal = tmp_path / "crashed" / f"session{JOURNAL_SUFFIX}"
    with open(journal, "a") as fh:
        fh.write("1.0,2.0,3")  # a write cut short by a crash
    rows, _ = read_journal(journal)
    assert len(rows) == 5
    assert recover(tmp_path) == []  # a live journal (locked by its recorder) is not touched
    rec.session.close()  # the process dies: the kernel drops its lock
    built = recover(tmp_path)
    assert built == [tmp_path / "crashed" / "session.xlsx"] and not journal.exists()
    assert openpyxl.load_workbook(built[0]).active.max_row == 6


def test_full_disk_is_reported_once_and_recording_stops(tmp_path):
    d = tmp_path / "full"
    d.mkdir()
    os.symlink("/dev/full", d / f"session{JOURNAL_SUFFIX}")
    messages = []
    rec = Recorder(tmp_path, {}, report=messages.append, session="full")
    for i in range(20):
        rec.record(row(i), "attitude", [False] * 6, [])  # must not raise
    assert not rec.active and len(messages) == 1 and "No space left" in messages[0]


def test_unusable_directory_is_reported(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    messages = []
    rec = Recorder(blocker / "logs", {}, report=messages.append)
    rec.record(row(0), "attitude", [False] * 6, [])
    rec.toggle_interval()
    assert rec.close() == []
    assert len(messages) == 1 and "logging stopped" in messages[0]


def test_two_recorders_in_one_directory_keep_their_logs(tmp_path):
    a = Recorder(tmp_path, {})
    a.record(row(0), "attitude", [False] * 6, [])
    b = Recorder(tmp_path, {})  # starts while a is recording: must not take a's journal
    for i in range(1, 4):
        a.record(row(i), "attitude", [False] * 6, [])
        b.record(row(i), "attitude", [False] * 6, [])
    assert a.session_dir != b.session_dir
    wa, wb = a.close(), b.close()
    assert openpyxl.load_workbook(wa[0]).active.max_row == 5
    assert openpyxl.load_workbook(wb[0]).active.max_row == 4


def test_a_workbook_that_cannot_be_written_does_not_raise(tmp_path):
    messages = []
    rec = Recorder(tmp_path, {}, report=messages.append, session="s")
    rec.record(row(0), "attitude", [False] * 6, [])
    rec.toggle_interval()
    rec.record(row(1), "attitude", [False] * 6, [])
    (tmp_path / "s" / "interval_1.xlsx.tmp").mkdir()  # xlsxwriter cannot create its file
    assert rec.toggle_interval() is None
    assert len(messages) == 1 and "cannot write" in messages[0]
    assert (tmp_path / "s" / f"interval_1{JOURNAL_SUFFIX}").exists()  # nothing recorded is lost
