"""System identification (uuvctl excite, uuvctl identify): a profile fitted
from a simulated flight of a known, perturbed vehicle recovers it; a yaw-only
flight fits yaw alone; bad logs are refused and change nothing; the
profile's thrust_scale and std_dev mean what they say.

The truth is the shipped BlueROV2 Heavy with every fitted parameter moved
by up to +-30 % (seeded), written as a profile; the flights have the
simulator's measurement noise on. Its values are read from that YAML here,
not from the fit's own parameter list."""

import csv
import json

import numpy as np
import pytest
import yaml
from known_truth import SNAME, perturbed, relative_errors, sname_values

from uuvctl.cli import main
from uuvctl.model.thruster_model import t200
from uuvctl.model.vehicle import ProfileError, Vehicle, load_profile, load_vehicle


@pytest.fixture(scope="module")
def truth_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("truth") / "truth.yaml"
    path.write_text(yaml.safe_dump(perturbed(), sort_keys=False))
    return path


@pytest.fixture(scope="module")
def full_fit(tmp_path_factory, truth_file):
    """Every DOF excited for 120 s, fitted from the shipped profile."""
    out = tmp_path_factory.mktemp("full")
    assert main(["excite", "--vehicle", str(truth_file), "--out", str(out / "log"), "--duration", "120"]) == 0
    assert main(["identify", str(out / "log"), "--vehicle", "bluerov2_heavy", "--out", str(out / "fit.yaml")]) == 0
    return out


def test_known_truth_every_excited_parameter_is_recovered_within_5_percent(full_fit):
    fit = json.loads((full_fit / "fit.json").read_text())
    truth = sname_values(perturbed())
    errors = relative_errors(fit, truth)
    # The manoeuvre excites what it should: every added mass, the quadratic
    # damping and the linear damping of the translations, W - B and the CG.
    must = {*SNAME["added_mass"], *SNAME["quadratic_damping"], "X_u", "Y_v", "Z_w", "W-B",
            "x_g-x_b", "y_g-y_b", "z_g-z_b"}
    assert must <= set(errors), f"not excited: {sorted(must - set(errors))}"
    worst = max(errors, key=errors.get)
    assert errors[worst] <= 0.05, {k: round(v * 100, 2) for k, v in errors.items()}
    # An unexcited parameter keeps the base's value, in the written profile too.
    base = sname_values(load_profile("bluerov2_heavy")[0])
    written = sname_values(yaml.safe_load((full_fit / "fit.yaml").read_text()))
    for name in fit["unexcited"]:
        assert written[name] == pytest.approx(base[name]), name
    # The overall thrust gain cannot be told from the added masses (the
    # module says why): it must be reported unexcited, not invented.
    assert "thrust_scale" in fit["unexcited"]


def test_the_fitted_profile_is_a_profile_every_command_accepts(full_fit, tmp_path):
    path = full_fit / "fit.yaml"
    text = path.read_text()
    assert text.startswith("# fit: fitted by uuvctl identify") and "base profile: bluerov2_heavy" in text
    vehicle = load_vehicle(path)
    fit = json.loads((full_fit / "fit.json").read_text())
    sd = vehicle.std_dev
    for p in fit["parameters"]:
        if p["field"] in ("linear_damping", "quadratic_damping", "added_mass"):
            got = sd[p["field"]][p["index"]]
            assert (np.isnan(got) if p["status"] == "unexcited" else got == pytest.approx(p["std"], rel=0.01))
    assert main(["step", "--vehicle", str(path), "--yaw", "90", "--duration", "2", "--out", str(tmp_path / "s")]) == 0
    assert (full_fit / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_held_out_steps_are_predicted_within_2_percent_of_the_true_trajectory(full_fit, truth_file):
    """The thesis' Table 3.2 steps and a position step, none in the log,
    flown by the same controller (its model: the shipped profile) on the true
    vehicle and on the fitted one."""
    from uuvctl.base import quaternion as quat
    from uuvctl.core.control import Gains
    from uuvctl.sim.scenarios import PATH_GAINS, STEP_GAINS, TABLE_3_2, Step, run_step

    truth, fitted, base = load_vehicle(truth_file), load_vehicle(full_fit / "fit.yaml"), load_vehicle("bluerov2_heavy")
    gaps = {}
    for step in TABLE_3_2 + (Step("to (2, 1, 1) m", position=(2.0, 1.0, 1.0)),):
        g = STEP_GAINS if step.is_attitude else PATH_GAINS
        gains = Gains(g["gains.position"], g["gains.attitude"], g["gains.damping"])
        true, fit, nominal = (run_step(v, step, gains, 6.0, controller_vehicle=base).trajectory
                              for v in (truth, fitted, base))
        for name, tr in (("fit", fit), ("base", nominal)):
            if step.is_attitude:
                gap = np.max(quat.error_angle(true.q, tr.q)) / step.rotation_rad
            else:
                gap = np.max(np.linalg.norm(true.x - tr.x, axis=1)) / np.linalg.norm(step.x_d)
            gaps[step.name, name] = gap
    assert max(v for (_, n), v in gaps.items() if n == "fit") <= 0.02, gaps
    # The test can fail: the shipped profile predicts them worse, several times over.
    assert max(v for (_, n), v in gaps.items() if n == "base") > 5 * max(v for (_, n), v in gaps.items() if n == "fit")


def test_a_yaw_only_log_fits_yaw_and_reports_the_other_dofs_unexcited(tmp_path, truth_file):
    assert main(["excite", "--vehicle", str(truth_file), "--out", str(tmp_path / "log"), "--dofs", "yaw",
                 "--duration", "60"]) == 0
    assert main(["identify", str(tmp_path / "log"), "--vehicle", "bluerov2_heavy", "--out",
                 str(tmp_path / "yaw.yaml")]) == 0
    fit = json.loads((tmp_path / "fit.json").read_text())
    status = {p["name"]: p["status"] for p in fit["parameters"]}
    assert status["N_|r|r"] == status["N_rdot"] == "fitted"
    others = [SNAME[f][i] for f in SNAME for i in range(5)]  # surge to pitch
    assert all(status[n] == "unexcited" for n in others), {n: status[n] for n in others}
    errors = relative_errors(fit, sname_values(perturbed()))
    assert max(errors.values()) <= 0.05, errors
    written = yaml.safe_load((tmp_path / "yaw.yaml").read_text())
    base, _ = load_profile("bluerov2_heavy")
    for field in SNAME:
        assert written[field][:5] == base[field][:5]
        assert written["std_dev"][field][:5] == [None] * 5
    # The same flight as a controller's journal (state and wrench, no thrusts) fits the same.
    journal = _as_journal(tmp_path / "log" / "excite.csv", tmp_path / "rec")
    assert main(["identify", str(journal), "--out", str(tmp_path / "j" / "yaw.yaml")]) == 0
    again = json.loads((tmp_path / "j" / "fit.json").read_text())
    assert again["fitted"] == fit["fitted"]
    for a, b in zip(again["parameters"], fit["parameters"]):
        assert a["value"] == pytest.approx(b["value"], rel=1e-6, abs=1e-12), a["name"]


def _journal(directory, t, s, tau, q_d, meta=None):
    """Rows of time, state (13), wrench and attitude setpoint written as the
    controller's recorder writes a session; returns its journal."""
    import shutil

    from uuvctl.log.recorder import Recorder

    rec = Recorder(directory, meta or {}, session="s")
    for tk, sk, wk, qk in zip(t, s, tau, q_d):
        rec.record([1e9 + tk, tk, *wk, *np.zeros(6), *sk[3:7], *qk, *sk[:3], *sk[:3], *sk[7:]], "attitude",
                   [False] * 6, [])
    journal = directory / "log.journal.csv"
    shutil.copy(directory / "s" / "session.journal.csv", journal)  # before the close builds it
    shutil.copy(directory / "s" / "session.meta.json", directory / "session.meta.json")
    rec.close()
    return journal


def _as_journal(path, directory):
    """An excite.csv as a controller's journal: the state and the wrench, no thrusts."""
    with open(path) as fh:
        rows = np.array(list(csv.reader(fh))[1:], dtype=float)
    return _journal(directory, rows[:, 0], rows[:, 1:14], rows[:, 14:20], rows[:, 4:8])


def _refused(args, tmp_path, capsys) -> str:
    """identify ARGS exits 2 with one line of reason and writes nothing."""
    capsys.readouterr()
    code = main(["identify", *args, "--out", str(tmp_path / "o" / "p.yaml")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("uuvctl identify: "), err
    assert not (tmp_path / "o").exists()  # nothing written
    return err


def test_a_missing_log_is_refused(tmp_path, capsys):
    assert "nowhere: no such file or directory" in _refused([str(tmp_path / "nowhere")], tmp_path, capsys)


def test_a_log_without_the_applied_wrench_is_refused(tmp_path, capsys):
    path = tmp_path / "state.csv"
    path.write_text("t,x,y,z,qw,qx,qy,qz,u,v,w,p,q,r\n" + "0,0,0,0,1,0,0,0,0,0,0,0,0,0\n" * 5)
    assert "no column tau_x (the applied wrench" in _refused([str(path)], tmp_path, capsys)


def test_a_log_too_short_is_refused(tmp_path, truth_file, capsys):
    assert main(["excite", "--vehicle", str(truth_file), "--out", str(tmp_path / "log"), "--duration", "8"]) == 0
    err = _refused([str(tmp_path / "log")], tmp_path, capsys)
    assert "too short" in err and "8.0 s" in err


def test_excite_logs_the_thrust_the_pwm_gives_and_the_wrench_it_makes(tmp_path):
    """On thrusters the logged thrust is the T200 curve's at the logged PWM
    (16 V), and the logged wrench is T f of those thrusts."""
    assert main(["excite", "--out", str(tmp_path), "--duration", "3"]) == 0
    with open(tmp_path / "excite.csv") as fh:
        rows = list(csv.reader(fh))
    col = {c: i for i, c in enumerate(rows[0])}
    data = np.array(rows[1:], dtype=float)
    assert len(data) == 120 and np.allclose(np.diff(data[:, 0]), 0.025)
    f = data[:, [col[f"t{i}"] for i in range(1, 9)]]
    pwm = data[:, [col[f"pwm{i}"] for i in range(1, 9)]]
    np.testing.assert_allclose(f, t200().pwm_to_thrust(pwm, 16.0), atol=1e-6)
    vehicle = load_vehicle("bluerov2_heavy")
    tau = data[:, [col[c] for c in ("tau_x", "tau_y", "tau_z", "tau_k", "tau_m", "tau_n")]]
    np.testing.assert_allclose(tau, f @ np.array(vehicle.T).T, atol=1e-5)
    meta = json.loads((tmp_path / "excite.json").read_text())
    assert meta["complete"] and meta["flown_s"] == pytest.approx(3.0) and meta["noise"]["attitude_rad"] > 0


def test_ctrl_c_in_excite_keeps_what_was_logged(tmp_path):
    from ros_harness import ctrl_c_after

    # 6000 s: on a quiet machine 600 s flew in 3.5 s, and a Ctrl-C after
    # the end met the interpreter's shutdown (killed by the signal, no message).
    code, _, err = ctrl_c_after(["excite", "--out", str(tmp_path), "--duration", "6000"], "exciting", delay=2.0)
    assert code == 130 and "Traceback" not in err and "interrupted (Ctrl-C); kept" in err, err
    with open(tmp_path / "excite.csv") as fh:
        rows = list(csv.reader(fh))
    meta = json.loads((tmp_path / "excite.json").read_text())
    assert len(rows) > 1 and not meta["complete"]
    assert float(rows[-1][0]) + 0.025 == pytest.approx(meta["flown_s"])  # every row flown is there, whole


def test_thrust_scale_scales_the_thrust_the_limits_and_the_pwm_that_asks_for_it():
    from uuvctl.core.drive import Drive
    from uuvctl.sim.thruster_plant import ThrusterPlant

    data, _ = load_profile("bluerov2_heavy")
    plain = Vehicle.from_dict(data)
    weak = Vehicle.from_dict({**data, "thrust_scale": [1.0, 1.0, 0.8, 1.0, 1.0, 1.0, 1.0, 1.0]})
    np.testing.assert_allclose(weak.f_max, plain.f_max * weak.thrust_scale)
    pwm = np.full(8, 1700.0)
    curve = t200().pwm_to_thrust(pwm, 16.0)
    np.testing.assert_allclose(ThrusterPlant(weak).thrust(pwm, 0.01), curve * weak.thrust_scale)
    # The drive asks the weak thruster for more PWM, so that the plant gives the thrust allocated.
    cmd = Drive(weak).command([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(ThrusterPlant(weak).thrust(cmd.pwm, 0.01), cmd.f, atol=1e-6)
    with pytest.raises(ProfileError, match="thrust_scale"):
        Vehicle.from_dict({**data, "thrust_scale": 0.0})
    assert Vehicle.from_dict(weak.to_dict()).thrust_scale.tolist() == weak.thrust_scale.tolist()


@pytest.mark.parametrize("std_dev, message", [
    ({"linear_damping": [0.1] * 5}, "std_dev.linear_damping: must be 6 values"),
    ({"buoyancy": [0.1]}, "std_dev.buoyancy: must be one number"),
    ({"mass": 0.1}, "std_dev.mass: no standard deviation for this field"),
    ({"added_mass": [0.1, -0.1, 0, 0, 0, 0]}, "must be >= 0"),
    ({"center_of_gravity": [0.0, float("nan"), 0.0]}, "must be finite"),
    ("0.1", "std_dev: must be a mapping"),
])
def test_a_bad_std_dev_is_refused_naming_the_field(std_dev, message):
    data, _ = load_profile("bluerov2_heavy")
    with pytest.raises(ProfileError, match=message.replace("(", r"\(")):
        Vehicle.from_dict({**data, "std_dev": std_dev})


def test_std_dev_reads_back_with_null_as_not_known():
    data, _ = load_profile("bluerov2_heavy")
    v = Vehicle.from_dict({**data, "std_dev": {"quadratic_damping": [0.1, None, 0.2, 0, 0, 0], "thrust_scale": 0.02}})
    assert np.isnan(v.std_dev["quadratic_damping"][1]) and v.std_dev["thrust_scale"] == 0.02
    assert Vehicle.from_dict(v.to_dict()).to_dict()["std_dev"]["quadratic_damping"] == [0.1, None, 0.2, 0, 0, 0]


def test_the_noise_is_estimated_from_the_log_itself():
    """White noise of a known sigma on a smooth motion: the fourth-difference
    estimate finds that sigma, per channel."""
    from uuvctl.sim.identify import make_record, noise_levels

    rng = np.random.default_rng(0)
    t = np.arange(4000) * 0.025
    s = np.zeros((len(t), 13))
    s[:, 0] = np.sin(0.5 * t)  # metres
    s[:, 3] = 1.0
    s[:, 7] = 0.5 * np.cos(0.5 * t)
    sigma = np.array([0.01, 0.02, 0.03, 0.0, 0.0, 0.0, 0.01, 0.01, 0.01, 0.005, 0.005, 0.005])
    s[:, :3] += sigma[:3] * rng.standard_normal((len(t), 3))
    s[:, 7:13] += sigma[6:] * rng.standard_normal((len(t), 6))
    found = noise_levels(make_record(t, s, np.zeros((len(t), 6))))
    moving = sigma > 0
    np.testing.assert_allclose(found[moving], sigma[moving], rtol=0.1)
    assert np.all(found[~moving] < 1e-3)  # a still attitude: the floor


def test_compare_shows_the_fitted_model_closer_to_the_plant_than_the_base(full_fit, truth_file, tmp_path):
    """The realism test (thesis 4.3) on a journal of the true vehicle's yaw
    90 step with Table 4.2's gains (c = 80, Kd = 0: only the hull damps it),
    replayed on the shipped profile and on the fitted one: the fitted one
    stays closer to the log."""
    from uuvctl.base import quaternion as quat
    from uuvctl.core.control import ATTITUDE, Gains
    from uuvctl.sim.dynamics import pack
    from uuvctl.sim.simulator import Simulator, pd_controller

    truth = load_vehicle(truth_file)
    meta = {"gains.position": 0.0, "gains.attitude": 80.0, "gains.damping": 0.0,
            "linear_control_z": False, "linear_control_xy": False}
    q_d = quat.from_euler(0.0, 0.0, np.radians(90.0))
    ctl = pd_controller(truth, Gains(0.0, 80.0, 0.0), np.zeros(3), q_d, ATTITUDE)
    traj = Simulator(truth, control_rate=40.0).run(ctl, pack(np.zeros(3), [1.0, 0, 0, 0], np.zeros(6)), 6.0,
                                                   record_every_step=False)
    level = np.tile(traj.s[0], (5, 1))  # five level ticks, then the step
    t = np.concatenate([np.arange(5) / 40.0, 5 / 40.0 + traj.t])
    journal = _journal(tmp_path, t, np.concatenate([level, traj.s]), np.zeros((len(t), 6)),
                       [[1.0, 0, 0, 0]] * 5 + [q_d] * len(traj.t), meta)
    out = tmp_path / "cmp"
    assert main(["compare", str(journal), "--vehicle", "bluerov2_heavy", "--fitted", str(full_fit / "fit.yaml"),
                 "--out", str(out)]) == 0
    doc = json.loads((out / "compare.json").read_text())
    assert doc["fitted_vehicle"] == "fit"
    assert doc["fitted_attitude_gap_deg"]["max"] < 0.2 * doc["attitude_gap_deg"]["max"], doc
    assert (out / "compare.png").stat().st_size > 20_000


def test_a_weak_thruster_is_found_relative_to_the_others(tmp_path):
    """Thruster 3 gives 80 % and thruster 7 110 % of the T200 curve's thrust;
    the log records the curve's (what a vehicle knows from its PWM). One
    gain per thruster is found relative to their mean, the unit of force of
    the log (an overall gain is not separable from the added masses)."""
    data, _ = load_profile("bluerov2_heavy")
    truth = [1.0, 1.0, 0.8, 1.0, 1.0, 1.0, 1.1, 1.0]
    path = tmp_path / "weak.yaml"
    path.write_text(yaml.safe_dump({**data, "thrust_scale": truth}))
    assert main(["excite", "--vehicle", str(path), "--out", str(tmp_path / "log"), "--duration", "50"]) == 0
    assert main(["identify", str(tmp_path / "log"), "--out", str(tmp_path / "fit.yaml"), "--thrust-scale",
                 "per-thruster", "--fix", "added_mass,linear_damping,quadratic_damping"]) == 0
    fitted = load_vehicle(tmp_path / "fit.yaml")
    np.testing.assert_allclose(fitted.thrust_scale, np.array(truth) / np.mean(truth), rtol=0.01)
    assert np.all(np.isfinite(fitted.std_dev["thrust_scale"]))


def test_robust_tuning_draws_its_models_with_the_profiles_std_dev():
    """tune --robust samples a profile's parameters with its own std_dev
    where it gives one (relative to the value), the default elsewhere."""
    from uuvctl.sim.robust import Uncertainty, sample_vehicles

    data, _ = load_profile("bluerov2_heavy")
    sd = [0.9, None, 0.0, 0.0, 0.0, 0.0]  # X_|u|u: 0.9 of 18.18 (5 %); Y_|v|v not known
    vehicle = Vehicle.from_dict({**data, "std_dev": {"quadratic_damping": sd}})
    unc = Uncertainty.of_profile(vehicle, Uncertainty.parse("20%"))
    assert unc.rel["quadratic_damping"][:2] == pytest.approx([0.9 / 18.18, 0.2])
    assert unc.rel["mass"] == 0.2
    draws = np.array([v.D_quad[:3] for v in sample_vehicles(vehicle, unc, 400, seed=1)])
    spread = np.std(np.log(draws / vehicle.D_quad[:3]), axis=0)  # log-normal: sigma = sqrt(log(1 + rel^2))
    np.testing.assert_allclose(spread[:2], np.sqrt(np.log1p(np.array([0.9 / 18.18, 0.2]) ** 2)), rtol=0.12)
    assert spread[2] == 0.0  # a deviation of 0: known exactly


def test_delayed_wrench_is_the_mean_of_the_late_held_wrench_over_each_sample():
    """identify.delayed against the definition, integrated finely: the
    wrench held from each row, arriving ``delay`` late, averaged over a sample."""
    from uuvctl.sim import identify as idf

    rng = np.random.default_rng(3)
    k, dt, delay = 40, 0.025, 0.0625  # 2.5 samples
    s = np.zeros((k, 13))
    s[:, 3] = 1.0
    record = idf.make_record(np.arange(k) * dt, s, rng.normal(size=(k, 6)))
    late = idf.delayed(record, delay)
    fine = np.arange(0, k * dt, dt / 1000) + dt / 2000  # midpoints of 1000 pieces per sample
    source = np.floor((fine - delay) / dt + 1e-12).astype(int)  # the row whose wrench acts at each instant
    for row, t in zip(range(len(late.t)), late.t):
        pieces = (fine >= t) & (fine < t + dt)
        expected = record.tau[source[pieces]].mean(axis=0)
        np.testing.assert_allclose(late.tau[row], expected, atol=1e-9)
    assert late.t[0] == pytest.approx(3 * dt)  # the first rows' wrench came before the log
    with pytest.raises(ValueError):
        idf.delayed(record, -0.01)


def test_an_input_delay_is_found_and_then_costs_the_fit_nothing(tmp_path, truth_file):
    """A yaw-only flight of the truth whose log carries each wrench 3 rows
    (75 ms at 40 Hz) before the thrust came, as a log flown through an
    autopilot's telemetry does. ``--delay auto`` finds the dead time and
    recovers yaw within 5 %; fitted as if there were none, the added inertia
    comes out far off."""
    assert main(["excite", "--vehicle", str(truth_file), "--out", str(tmp_path / "log"), "--dofs", "yaw",
                 "--duration", "60"]) == 0
    path = tmp_path / "log" / "excite.csv"
    with open(path) as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    # the applied wrench, the thrusts (t1..tn) and the PWM
    moved = [i for i, c in enumerate(header) if c.startswith(("tau_", "pwm")) or (c[0] == "t" and c[1:].isdigit())]
    assert len(moved) == 6 + 8 + 8, header
    early = []
    for k in range(len(body) - 3):
        row = list(body[k])
        for i in moved:
            row[i] = body[k + 3][i]  # logged at row k, acted from row k + 3
        early.append(row)
    (tmp_path / "late").mkdir()
    with open(tmp_path / "late" / "excite.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([header, *early])
    truth = sname_values(perturbed())
    errors = {}
    for delay in ("auto", "0"):
        out = tmp_path / f"fit-{delay}"
        assert main(["identify", str(tmp_path / "late"), "--vehicle", "bluerov2_heavy", "--out",
                     str(out / "yaw.yaml"), "--delay", delay]) == 0
        fit = json.loads((out / "fit.json").read_text())
        errors[delay] = relative_errors(fit, truth)
        if delay == "auto":
            assert fit["input_delay"]["delay_s"] == pytest.approx(0.075, abs=0.006), fit["input_delay"]
    print({d: {k: round(v * 100, 1) for k, v in e.items()} for d, e in errors.items()})
    assert max(errors["auto"].values()) <= 0.05, errors["auto"]
    assert errors["0"].get("N_rdot", 1.0) > 0.1, errors["0"]
