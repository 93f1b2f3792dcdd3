"""The realism test on a plant we did not write: ArduSub SITL excited
through the bridge (``uuvctl excite --ros``), fitted from the shipped
profile (``uuvctl identify``), then flown through table 4.1's steps with
the controller and predicted by the built-in simulator with the shipped
and the fitted profile.

    python -m uuvctl.ros.fit_ardusub --out runs/fit-sitl [--duration 120] [--steps all]

The figure of merit is the RMS attitude difference, prediction against
SITL's ground truth (SIM_STATE), over each step's hold: the rotation
angle between SITL's attitude relative to where the step started and the
prediction's (from level, as the built-in run starts). The excitation runs
at real time (the excite node and the bridge run on the wall clock:
SIM_SPEEDUP 1); the steps at ``speedup``, timed on the autopilot's clock
as the demo does.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from uuvctl.app.demo import DemoError
from uuvctl.base import quaternion as quat
from uuvctl.ros import demo_ardusub as da
from uuvctl.ros.pilot import Pilot, localhost_discovery
from uuvctl.ros.plants import SitlPlant
from uuvctl.ros.supervisor import run_on_ros
from uuvctl.sim.experiment import SITL_FLIGHT, STEPS

# m: the hold under the excitation; its heave swings the vehicle some 2 m
# about it, and the open-water model identify fits has no surface.
EXCITE_DEPTH = 4.0
LEAD = 30.0  # s of the weak hold alone first: down from the surface to the hold, not logged
# Hz of the bridge's state: at 50 Hz the state a 40 Hz tick logs is 0-20 ms
# old, and on uuvctl's physics that jitter cost the added masses 10-17 %.
TELEMETRY_HZ = 100.0
# s: SITL on a loaded machine stalls for a second or two (its heartbeat
# lapses); the rows of a stall are not logged and split the log instead.
STALE = 3.0


def _uuvctl(args: list[str], log: Path, timeout: float) -> int:
    """``uuvctl ARGS`` as a process of this interpreter, output to ``log``."""
    with open(log, "w") as fh:
        return subprocess.run([sys.executable, "-m", "uuvctl.cli", *args], stdout=fh, stderr=subprocess.STDOUT,
                              timeout=timeout, env=os.environ.copy()).returncode


def mirrored(q) -> np.ndarray:
    """The attitudes ``q`` (w, x, y, z) mirrored through the body's x-z
    plane: the same manoeuvre turned the other way in roll and yaw (the
    vehicle is symmetric port to starboard), pitch kept."""
    return np.asarray(q) * np.array([1.0, -1.0, 1.0, -1.0])


def attitude_rms(sitl_step: dict, predicted, either_way: bool = False) -> float:
    """RMS rotation angle (rad) between SITL's attitude relative to its start
    and the prediction's (t, q from level), at SITL's samples.
    ``either_way``: a step whose direction is a coin toss (a 180 deg turn:
    either way reaches it, and noise decides): compared with the prediction
    turned the same way as SITL did, that is the smaller of the RMS against
    the prediction and against its mirror image."""
    t, q, _ = sitl_step["trajectory"]
    tp, qp = predicted
    q_rel = np.array([quat.multiply(quat.conjugate(sitl_step["start"]), qi) for qi in q])
    idx = np.clip(np.searchsorted(tp, t), 0, len(tp) - 1)  # the prediction's sample at or after each
    rms = []
    for path in (qp, mirrored(qp)) if either_way else (qp,):
        err = np.array([quat.error_angle(path[i], qr) for i, qr in zip(idx, q_rel)])
        rms.append(float(np.sqrt(np.mean(err ** 2))))
    return min(rms)


def fit_on_sitl(out: Path, binary: str | None, duration: float, steps, speedup: float, excite_args=(),
                identify_args=(), progress=print, physics: str = "submarine", truth: str = "bluerov2_heavy") -> dict:
    """Excite, fit, fly the steps; the figures (see the module's doc).
    ``physics`` flies the vehicle (:data:`uuvctl.sitl.ardusub.PHYSICS`);
    on ``"uuvctl"`` it flies the profile ``truth``, every node runs on
    SITL's clock and the excitation too runs at ``speedup``."""
    localhost_discovery()
    out.mkdir(parents=True, exist_ok=True)
    flight = SITL_FLIGHT.only(steps)
    # FileNotFoundError without the binary
    plant = SitlPlant(out, speedup, binary, progress, flight, physics=physics, vehicle=truth)
    plant.bridge_params["telemetry_rate"] = TELEMETRY_HZ
    pilots = []
    excite_dir, fitted = out / "excite", out / "fitted.yaml"

    def body():
        plant.start(controller=False)  # the excitation drives the bridge itself
        pilot = Pilot(plant)
        pilots.append(pilot)
        progress("[fit] waiting for ArduSub's navigation filter ...")
        pilot.wait(plant.ready, 300.0, "a position from ArduSub")
        plant.wall_paced("the excitation")
        pace = "on SITL's clock" if plant.sim_time else "at real time"
        progress(f"[fit] excite --ros for {duration:g} s {pace} ...")
        t0 = time.monotonic()
        code = _uuvctl(["excite", "--ros", "--duration", f"{duration:g}", "--depth", f"{EXCITE_DEPTH:g}",
                        "--out", str(excite_dir), "--stale", f"{STALE:g}", "--lead", f"{LEAD:g}", *excite_args,
                        *plant.ros_args],
                       out / "excite.log", duration + 400)
        if code != 0:
            raise DemoError(f"uuvctl excite --ros exited {code}; see {out / 'excite.log'}")
        excite_wall = time.monotonic() - t0
        if not plant.sim_time:
            plant.set_speedup(speedup, "the steps")
        plant.start_controller()
        plant.arm()
        x, yaw = plant.pose()
        x_hold = np.array([x[0], x[1], flight.hold_depth])
        level = quat.from_euler(0, 0, yaw)
        pilot.hold(x_hold, level, flight.level_before)
        return {"excite_wall_s": excite_wall, "steps": da.truth_steps(pilot, x_hold, level, progress, flight)}

    code, sitl = run_on_ros(body, da.closer(plant, pilots))
    if code:
        raise DemoError(f"the SITL part failed (exit {code}); see {out}")
    progress("[fit] identify ...")
    t0 = time.monotonic()
    code = _uuvctl(["identify", str(excite_dir), "--vehicle", "bluerov2_heavy", "--out", str(fitted),
                    *identify_args], out / "identify.log", 600)
    if code != 0:
        raise DemoError(f"uuvctl identify exited {code}: {(out / 'identify.log').read_text().strip()[-300:]}")
    fit_wall = time.monotonic() - t0
    shipped = da.builtin("bluerov2_heavy", flight, depth=False, mission=False, trajectories=True)
    # The controller on SITL compensates with the shipped profile's g (eq. 2.11): so does the prediction.
    fit = da.builtin(str(fitted), flight, depth=False, mission=False, trajectories=True, controller="bluerov2_heavy")
    doc = {"excite_s": duration, "excite_wall_s": sitl["excite_wall_s"], "fit_wall_s": fit_wall, "steps": {}}
    names = [s.name for s in steps]
    for step in steps:
        name, s = step.name, sitl["steps"][step.name]
        either = step.half_turn  # which way a half turn goes is SITL's noise
        doc["steps"][name] = {
            "rms_shipped_deg": float(np.degrees(attitude_rms(s, shipped["steps"][name]["trajectory"], either))),
            "rms_fitted_deg": float(np.degrees(attitude_rms(s, fit["steps"][name]["trajectory"], either))),
            "final_error_deg": {"sitl": s["final_error_deg"], "shipped": shipped["steps"][name]["final_error_deg"],
                                "fitted": fit["steps"][name]["final_error_deg"]}}
    rms = lambda key: float(np.sqrt(np.mean([d[key] ** 2 for d in doc["steps"].values()])))  # noqa: E731
    doc["rms_shipped_deg"], doc["rms_fitted_deg"] = rms("rms_shipped_deg"), rms("rms_fitted_deg")
    doc["reduction"] = 1.0 - doc["rms_fitted_deg"] / doc["rms_shipped_deg"]
    np.savez(out / "sitl_steps.npz", **{f"{name}/{k}": np.asarray(v) for name in names
                                        for k, v in zip(("t", "q", "q_d"), sitl["steps"][name]["trajectory"])},
             **{f"{name}/start": sitl["steps"][name]["start"] for name in names})
    fit_doc = json.loads((out / "fit.json").read_text())
    doc["fit"] = fit_doc["held_out"]
    doc["input_delay_s"] = fit_doc.get("input_delay", {}).get("delay_s")
    if physics == "uuvctl":  # the truth is known: how close the full stack comes, beside the built-in simulator
        doc["truth"] = against_truth(out, truth, duration, fit_doc, excite_args, identify_args, progress)
    (out / "sitl_fit.json").write_text(json.dumps(doc, indent=2) + "\n")
    return doc


def against_truth(out: Path, truth: str, duration: float, fit_doc: dict, excite_args, identify_args,
                  progress) -> dict:
    """Each parameter the full stack fitted, against the profile that flew,
    beside the same excitation fitted on the built-in simulator (the same
    model with no autopilot, estimator, telemetry or latency in the loop):
    what those cost. Values by SNAME name; errors relative to the truth."""
    from uuvctl.model.vehicle import load_vehicle
    from uuvctl.sim.identify import candidates

    progress("[fit] the same excitation and fit on the built-in simulator ...")
    builtin = out / "builtin"
    code = _uuvctl(["excite", "--vehicle", truth, "--duration", f"{duration:g}", "--out", str(builtin / "excite"),
                    "--lead", f"{LEAD:g}", *excite_args], out / "builtin_excite.log", 600)
    if code == 0:
        # No autopilot in that loop, so no dead time to find (the last --delay wins).
        code = _uuvctl(["identify", str(builtin / "excite"), "--vehicle", "bluerov2_heavy", "--out",
                        str(builtin / "fitted.yaml"), *identify_args, "--delay", "0"], out / "builtin_identify.log",
                       600)
    if code != 0:
        raise DemoError(f"the built-in fit failed (exit {code}); see {out}")
    known = {p.name: p.base for p in candidates(load_vehicle(truth))}
    fitted = {p["name"]: p["value"] for p in fit_doc["parameters"] if p["status"] == "fitted"}
    on_builtin = {p["name"]: p["value"] for p in json.loads((builtin / "fit.json").read_text())["parameters"]
                  if p["status"] == "fitted"}

    def error(name, value):
        return None if value is None or not known[name] else abs(value - known[name]) / abs(known[name])

    rows = {}
    for name in known:
        if name in fitted or name in on_builtin:
            rows[name] = {"truth": known[name], "sitl": fitted.get(name), "builtin": on_builtin.get(name),
                          "sitl_error": error(name, fitted.get(name)),
                          "builtin_error": error(name, on_builtin.get(name))}
    return {"profile": truth, "parameters": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m uuvctl.ros.fit_ardusub", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs") / time.strftime("fit-sitl-%Y%m%d-%H%M%S"))
    ap.add_argument("--sitl", metavar="PATH", help="ArduSub SITL binary [$UUVCTL_ARDUSUB_SITL]")
    ap.add_argument("--duration", type=float, default=120.0, help="excitation, s at real time [%(default)s]")
    ap.add_argument("--steps", default="all", help="comma-separated step names of table 4.1, or all")
    ap.add_argument("--speedup", type=float, default=3.0,
                    help="SITL's speed-up for the steps, and on uuvctl's physics for everything [%(default)s]")
    ap.add_argument("--physics", choices=("submarine", "uuvctl"), default="submarine",
                    help="SITL's physics: its own SIM_Submarine, or uuvctl sitl-physics in lock step [%(default)s]")
    ap.add_argument("--truth", help="with --physics uuvctl: the profile the physics flies, which the fit is "
                                    "compared with [bluerov2_heavy]")
    args, extra = ap.parse_known_args(argv)
    if args.truth is not None and args.physics != "uuvctl":
        ap.error("--truth: only with --physics uuvctl (SIM_Submarine's parameters are not a profile)")
    steps = STEPS if args.steps == "all" else tuple(s for s in STEPS if s.name in args.steps.split(","))
    if not steps:
        ap.error(f"--steps: none of {args.steps!r} is a step of table 4.1 ({', '.join(s.name for s in STEPS)})")
    try:
        doc = fit_on_sitl(args.out, args.sitl, args.duration, steps, args.speedup, identify_args=extra,
                          physics=args.physics, truth=args.truth or "bluerov2_heavy")
    except FileNotFoundError as exc:
        print(f"fit_ardusub: {exc}", file=sys.stderr)
        return 2
    except DemoError as exc:
        print(f"fit_ardusub: {exc}", file=sys.stderr)
        return 1
    print(json.dumps({k: v for k, v in doc.items() if k not in ("fit", "truth")}, indent=2))
    if "truth" in doc:
        print(truth_table(doc["truth"]))
    return 0


def truth_table(truth: dict) -> str:
    """The per-parameter comparison as a Markdown table."""
    def pct(v):
        return "-" if v is None else f"{100 * v:.1f} %"

    lines = [f"| parameter | truth ({truth['profile']}) | SITL, full stack | error | built-in | error |",
             "|---|---|---|---|---|---|"]
    for name, r in truth["parameters"].items():
        lines.append(f"| {name} | {r['truth']:.4g} | {'-' if r['sitl'] is None else format(r['sitl'], '.4g')} | "
                     f"{pct(r['sitl_error'])} | {'-' if r['builtin'] is None else format(r['builtin'], '.4g')} | "
                     f"{pct(r['builtin_error'])} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
