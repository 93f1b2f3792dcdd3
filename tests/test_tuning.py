"""`uuvctl tune`: the batch sweep against one-at-a-time step responses, the
pick against its definition, the thrust limits, and the command's files."""

import csv
import json
import math

import numpy as np
import pytest

from uuvctl.cli import main
from uuvctl.core.control import Gains, Limits
from uuvctl.model.vehicle import load_vehicle
from uuvctl.sim.scenarios import Step, run_step
from uuvctl.sim.tuning import parse_range, sweep

ROV = load_vehicle("bluerov2_heavy")
YAW90 = Step("yaw 90", yaw=90.0)
C, KD = (10.0, 20.0, 40.0), (2.0, 5.0, 12.0)


@pytest.fixture(scope="module")
def grid():
    return sweep(ROV, YAW90, C, KD, duration=6.0, max_overshoot_pct=1.0)


def test_every_candidate_equals_its_own_step_response(grid):
    assert [(cand.c, cand.Kd) for cand in grid.candidates] == [(c, kd) for c in C for kd in KD]
    for cand in grid.candidates:
        single = run_step(ROV, YAW90, Gains(0.0, cand.c, cand.Kd), duration=6.0).metrics
        # The single run records every 1 ms step, the sweep each 25 ms tick:
        # the same flight, sampled more coarsely.
        assert cand.metrics.overshoot_pct == pytest.approx(single.overshoot_pct, abs=0.05)
        assert cand.metrics.rise_time_s == pytest.approx(single.rise_time_s, abs=0.03)
        if math.isfinite(single.settling_time_s):
            assert cand.metrics.settling_time_s == pytest.approx(single.settling_time_s, abs=0.03)


def test_the_pick_is_the_soonest_to_settle_within_the_overshoot_bound(grid):
    pick = grid.candidates[grid.best]
    assert pick.meets and pick.metrics.overshoot_pct <= 1.0
    for cand in grid.candidates:
        if cand.metrics.overshoot_pct <= 1.0 and math.isfinite(cand.metrics.settling_time_s):
            assert cand.metrics.settling_time_s >= pick.metrics.settling_time_s
    # A low-damping, high-stiffness pair overshoots: it is not a candidate.
    soft = next(c for c in grid.candidates if (c.c, c.Kd) == (40.0, 2.0))
    assert soft.metrics.overshoot_pct > 1.0 and not soft.meets


def test_thrust_limits_bound_what_the_vehicle_gets():
    limited = sweep(ROV, YAW90, (40.0,), (5.0,), duration=6.0, thrust_limits=Limits(torque=5.0))
    free = sweep(ROV, YAW90, (40.0,), (5.0,), duration=6.0)
    applied = limited.trajectories.tau[:, 0]
    assert np.linalg.norm(applied[:, 3:], axis=1).max() <= 5.0 + 1e-9
    assert limited.candidates[0].saturated and not free.candidates[0].saturated
    assert limited.candidates[0].peak_torque > 5.0  # what the law asked for
    # Less torque turns the vehicle no faster.
    assert limited.candidates[0].metrics.rise_time_s > free.candidates[0].metrics.rise_time_s


def test_ranges_parse_and_bad_ones_are_refused():
    assert parse_range("20") == (20.0,)
    assert parse_range("5,10") == (5.0, 10.0)
    assert parse_range("1:3:3") == (1.0, 2.0, 3.0)
    for bad in ("1:3", "3:1:4", "a", "1:2:0", "nan:1:2"):
        with pytest.raises(ValueError):
            parse_range(bad)
    with pytest.raises(ValueError, match="Kd"):
        sweep(ROV, YAW90, (20.0,), (-1.0,))


def test_tune_command_writes_the_table_the_pick_and_the_figures(tmp_path, capsys):
    out = tmp_path / "tune"
    assert main(["tune", "--yaw", "90", "--c", "10,20,40", "--kd", "2,5,12", "--duration", "6",
                 "--max-torque", "30", "--out", str(out)]) == 0
    with open(out / "tune.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 9
    doc = json.loads((out / "tune.json").read_text())
    assert doc["combinations"] == 9 and doc["thrust_limits"]["torque_Nm"] == 30.0
    settled = [r for r in rows if r["meets_bounds"] == "True"]
    assert doc["meeting_the_bounds"] == len(settled)
    assert doc["pick"]["settling_time_s"] == min(float(r["settling_time_s"]) for r in settled)
    assert (out / "tune.png").stat().st_size > 10_000 and (out / "response.png").stat().st_size > 10_000
    assert "pick: Kx = 0" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--c", "1:2", "--out", str(tmp_path / "bad")])
    assert exc.value.code == 2


def test_tune_a_position_step_maps_kx_against_kd(tmp_path, capsys):
    out = tmp_path / "depth"
    assert main(["tune", "--z", "1", "--kx", "20,40", "--c", "20", "--kd", "20,40", "--duration", "8",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "tune.json").read_text())
    assert doc["mode"] == "position" and doc["combinations"] == 4
    pick = doc["pick"]
    assert pick is not None and "steady_state_error_m" in pick and pick["overshoot_pct"] <= 2.0
    assert "ss error" in capsys.readouterr().out and (out / "response.png").exists()
