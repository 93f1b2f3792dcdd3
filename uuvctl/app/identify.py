"""``uuvctl identify``: a vehicle profile fitted to logs
(:mod:`uuvctl.sim.identify`), written as a YAML every command accepts,
with fit.json and fit.png beside it.

A log is the folder ``uuvctl excite`` wrote, a CSV with its columns (or a
``uuvctl step`` response.csv), or anything ``uuvctl plot`` reads: a
controller's workbook or journal, a rosbag2 bag, a demo's output. Those
record the wrench the controller commanded, which is the applied one only
while no thruster saturates.
"""

from __future__ import annotations

import datetime
import json
import sys
from pathlib import Path

import numpy as np

from uuvctl.app.args import finite_float, positive
from uuvctl.app.flight import CSV_COLUMNS, LOG_NAME

STATE_COLUMNS, WRENCH_COLUMNS = tuple(CSV_COLUMNS[1:14]), tuple(CSV_COLUMNS[14:20])


def add_parser(sub) -> None:
    from uuvctl.sim.identify import THRUST_SCALES

    cmd = sub.add_parser(
        "identify", help="fit a vehicle profile to logs (damping, added mass, W - B, CG, thrust scale)",
        description="Fit a base profile's damping, added mass, net weight W - B, CG-CB offset and thrust "
        "scale to one or more logs, and write the fitted profile (YAML), fit.json and fit.png. "
        "Parameters the logs do not excite keep the base's values and are reported.")
    cmd.add_argument("logs", nargs="+", type=Path, metavar="LOG",
                     help=f"a folder from `uuvctl excite` ({LOG_NAME}), a CSV of its columns, a controller's "
                     "workbook or journal, a rosbag2 bag or a demo's output")
    cmd.add_argument("--vehicle", default="bluerov2_heavy", help="the base profile, name or YAML path [%(default)s]")
    cmd.add_argument("--out", type=Path, required=True, help="the fitted profile to write (.yaml)")
    cmd.add_argument("--name", help="the fitted vehicle's name [the --out file's stem]")
    cmd.add_argument("--report", type=Path, help="folder for fit.json and fit.png [the --out file's]")
    cmd.add_argument("--thrust-scale", choices=THRUST_SCALES, default="single",
                     help="fit one thrust gain, one per thruster (needs the thrusts in the log) or none "
                     "[%(default)s]")
    cmd.add_argument("--fix", default="",
                     help="parameters to hold at the base's values: names (N_r), fields (added_mass) or DOFs "
                     "(yaw), comma-separated")
    cmd.add_argument("--window", type=positive, default=2.0, help="length of a fitted window, s [%(default)s]")
    cmd.add_argument("--max-std", type=finite_float, default=2.0,
                     help="fit a parameter only if the logs pin it within this percentage of its scale "
                     "(1 sigma) [%(default)s]")
    cmd.add_argument("--frames", choices=("ned", "enu"), default="ned",
                     help="frame convention of recorded topics (bags, demo output) [%(default)s]")
    cmd.add_argument("--ns", help="the vehicle, in a bag or demo output of several (e.g. /rov2)")
    cmd.add_argument("--delay", default="0", metavar="S|auto",
                     help="dead time from a logged wrench to the thrust it makes, s, or auto: find it within "
                          f"0..{AUTO_DELAY_MAX:g} s (a log flown through an autopilot and its telemetry) [%(default)s]")
    cmd.set_defaults(func=run, parser=cmd)


def read_log(path: Path, frames: str = "ned", ns: str | None = None):
    """One log as a :class:`~uuvctl.sim.identify.Record`; raises
    IdentifyError (or OSError) with a one-line reason."""
    from uuvctl.sim.identify import IdentifyError, make_record

    if not path.exists():
        raise IdentifyError(f"{path}: no such file or directory")
    csv_path = path / LOG_NAME if path.is_dir() and (path / LOG_NAME).is_file() else path
    if csv_path.suffix == ".csv" and not csv_path.name.endswith(".journal.csv"):
        return _read_csv(csv_path)
    from uuvctl.log.load import load_log

    try:
        log = load_log(path, frames, ns)
    except (OSError, ValueError) as exc:
        raise IdentifyError(str(exc).splitlines()[0]) from None
    s = np.column_stack([log.x, log.q, log.nu])
    return make_record(log.t, s, log.tau, None, str(path))


def _read_csv(path: Path):
    from uuvctl.sim.identify import IdentifyError, make_record

    try:
        with open(path) as fh:
            header = fh.readline().strip().split(",")
            rows = [line for line in fh if line.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentifyError(f"{path}: cannot read it ({exc})") from None
    missing = [c for c in ("t",) + STATE_COLUMNS + WRENCH_COLUMNS if c not in header]
    if missing:
        what = "the applied wrench" if set(missing) <= set(WRENCH_COLUMNS) else "the time and the state"
        raise IdentifyError(f"{path}: no column {missing[0]} ({what}: identify needs t, {', '.join(STATE_COLUMNS)}, "
                            f"{', '.join(WRENCH_COLUMNS)})")
    try:
        table = np.array([[float(x) for x in line.split(",")] for line in rows], dtype=float).reshape(-1, len(header))
    except ValueError:
        raise IdentifyError(f"{path}: a row is not {len(header)} numbers") from None
    col = {c: i for i, c in enumerate(header)}
    thrusts = []
    while f"t{len(thrusts) + 1}" in col:
        thrusts.append(col[f"t{len(thrusts) + 1}"])
    return make_record(table[:, col["t"]], table[:, [col[c] for c in STATE_COLUMNS]],
                       table[:, [col[c] for c in WRENCH_COLUMNS]], table[:, thrusts] if thrusts else None, str(path))


#: s: the longest dead time ``--delay auto`` tries (telemetry, ROS and the autopilot's loop)
AUTO_DELAY_MAX = 0.15


def _delay_arg(text: str, parser) -> float | None:
    """--delay: seconds (0..1), or None for auto."""
    if text == "auto":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and 0 <= value <= 1.0):
        parser.error(f"--delay: seconds within 0..1, or auto; got {text!r}")
    return value


def run(args, parser) -> int:
    import yaml

    from uuvctl.app.args import vehicle_arg
    from uuvctl.model.vehicle import ProfileError, Vehicle, load_profile
    from uuvctl.sim import identify as idf

    base = vehicle_arg(args, parser)
    base_data, _ = load_profile(args.vehicle)
    if args.out.suffix not in (".yaml", ".yml"):
        parser.error(f"--out: the profile must be a .yaml file, got {args.out}")
    if not 0 < args.max_std < 100:
        parser.error(f"--max-std: a percentage in (0, 100), got {args.max_std:g}")
    delay = _delay_arg(args.delay, parser)
    fix = [f.strip() for f in args.fix.split(",") if f.strip()]
    params = idf.candidates(base, args.thrust_scale)
    unknown = [f for f in fix if not any(idf.matches(p, f) for p in params)]
    if unknown:
        parser.error(f"--fix: {unknown[0]!r} names no parameter, field or DOF (e.g. N_r, added_mass, yaw)")
    try:
        records = [read_log(p, args.frames, args.ns) for p in args.logs]
        record = idf.merge(records)
        options = {"window_s": args.window, "max_rel_std": args.max_std / 100}
        if delay is None:
            result, search = idf.fit_delay(record, base, AUTO_DELAY_MAX, params, fix, **options)
        else:
            result, search = idf.fit(idf.delayed(record, delay), base, params, fix, **options), {"delay_s": delay}
    except idf.IdentifyError as exc:
        return _refuse(str(exc))
    if not result.fitted.any():
        return _refuse(f"{record.source}: the log pins none of the parameters within {args.max_std:g} % "
                       "(nothing moved enough): excite the vehicle first (uuvctl excite)")
    name = args.name or args.out.stem
    data = idf.fitted_profile(base_data, base, result)
    data.update(name=name, description=f"{base.name} fitted to {_logs(args.logs)}",
                source=f"uuvctl identify on {datetime.date.today().isoformat()}, base profile {base.name}")
    data.pop("notes", None)
    try:
        fitted = Vehicle.from_dict(data, name=name)  # the file must load as any profile does
    except ProfileError as exc:
        parser.error(f"the fitted profile is not valid ({exc}): the logs do not fit this model")
    report = args.report or args.out.parent
    doc = {**fit_document(result, base, fitted, args, record), "input_delay": search}
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        report.mkdir(parents=True, exist_ok=True)
        args.out.write_text(_header(result, base, args, record) + yaml.safe_dump(
            data, sort_keys=False, default_flow_style=None, width=110))
        (report / "fit.json").write_text(json.dumps(doc, indent=2) + "\n")
        save_fit_figure(report / "fit.png", result, base.name, name)
    except OSError as exc:
        parser.error(f"cannot write the fit: {exc}")
    for line in summary(result):
        print(line)
    if delay is None:
        def rms(pairs) -> str:
            return ", ".join(f"{d * 1e3:.1f} ms {c:.3g}" for d, c in pairs)

        print(f"input delay found: {search['delay_s'] * 1e3:.1f} ms (residual RMS of the full fits: "
              f"{rms(search['tried'])}; of the scan's short fits: {rms(search['scan'])})")
    print(f"wrote {args.out}, {report / 'fit.json'} and {report / 'fit.png'}")
    return 0


def _refuse(reason: str) -> int:
    """A log identify cannot fit: one line, exit code 2, nothing written."""
    print(f"uuvctl identify: {reason}", file=sys.stderr)
    return 2


def _logs(paths) -> str:
    return ", ".join(str(p) for p in paths)


def _fmt(value: float) -> str:
    return f"{value:.6g}"


def _header(result, base, args, record) -> str:
    """The comment block: how the profile was made."""
    h = result.holdout
    lines = [f"{args.name or args.out.stem}: fitted by uuvctl identify on {datetime.date.today().isoformat()}",
             f"base profile: {base.name} ({args.vehicle})",
             f"logs: {_logs(args.logs)}",
             f"  {record.duration:.1f} s at {1 / record.dt:.0f} Hz; {result.stats['windows']} windows of "
             f"{result.stats['window_s']:g} s fitted, {h['windows']} of {h['window_s']:.0f} s held out",
             f"weighted residual RMS (1 = the noise): base {result.stats['residual_rms_base']:.3g}, "
             f"fit {result.stats['residual_rms_fit']:.3g}",
             f"held-out prediction RMS ({h['window_s']:.0f} s windows), base -> fit: {_holdout_text(h)}",
             "fitted (value +- 1 sigma; std_dev below):"]
    fitted = [f"{p.name} {_fmt(v)} +- {s:.3g}" for p, v, s, f in
              zip(result.parameters, result.values, result.std, result.fitted) if f]
    lines += _wrap(fitted)
    held = [p.name for p, f in zip(result.parameters, result.fitted) if not f]
    lines.append(f"unexcited, kept at the base's values (the logs pin them worse than {args.max_std:g} %):")
    lines += _wrap(held) if held else ["  none"]
    return "".join(f"# {line}\n" for line in lines)


def _wrap(items, width: int = 100) -> list[str]:
    out, line = [], "  "
    for item in items:
        if len(line) + len(item) + 2 > width and line.strip():
            out.append(line.rstrip(", "))
            line = "  "
        line += item + ", "
    if line.strip():
        out.append(line.rstrip(", "))
    return out


def fit_document(result, base, fitted, args, record) -> dict:
    """fit.json: the parameters with their deviations beside the base's, the
    residuals, the held-out prediction error, the noise found."""
    def clean(v):
        return None if not np.isfinite(v) else float(v)

    from uuvctl.sim.identify import CHANNELS

    noise = dict(zip(("x", "y", "z", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r"), map(float, result.noise)))
    return {
        "profile": str(args.out), "name": fitted.name, "base": base.name, "logs": [str(p) for p in args.logs],
        "date": datetime.date.today().isoformat(), "duration_s": record.duration, "period_s": record.dt,
        "max_rel_std": args.max_std / 100, "thrust_scale": args.thrust_scale, "fixed": args.fix,
        "parameters": [{"name": p.name, "field": p.field, "index": p.index, "base": p.base, "value": float(v),
                        "std": clean(s), "std_passed_on": clean(sh), "rel_std": clean(r),
                        "status": "fitted" if f else "unexcited"}
                       for p, v, s, sh, r, f in zip(result.parameters, result.values, result.std, result.std_held,
                                                    result.rel_std, result.fitted)],
        "fitted": [p.name for p, f in zip(result.parameters, result.fitted) if f],
        "unexcited": [p.name for p, f in zip(result.parameters, result.fitted) if not f],
        "fit": result.stats, "held_out": result.holdout,
        "noise": {"units": {k: v for k, v in zip(CHANNELS, ("m", "rad", "m/s", "rad/s"))}, **noise},
    }


def summary(result) -> list[str]:
    """The lines printed: what was fitted and how well it predicts held-out data."""
    h = result.holdout
    n = int(result.fitted.sum())
    lines = [f"fitted {n} of {len(result.parameters)} parameters in {result.stats['fit_time_s']:.1f} s "
             f"({result.stats['windows']} windows); weighted residual RMS {result.stats['residual_rms_base']:.3g} "
             f"-> {result.stats['residual_rms_fit']:.3g}"]
    for p, v, s, f in zip(result.parameters, result.values, result.std, result.fitted):
        if f:
            lines.append(f"  {p.name:>16}: {_fmt(p.base):>10} -> {_fmt(v):>10} +- {_fmt(s)}")
    held = [p.name for p, f in zip(result.parameters, result.fitted) if not f]
    if held:
        lines.append(f"  unexcited (kept): {', '.join(held)}")
    lines.append(f"held-out prediction RMS ({h['windows']} windows of {h['window_s']:.0f} s), base -> fit: "
                 f"{_holdout_text(h)}")
    return lines


def _holdout_text(h: dict) -> str:
    """The held-out prediction errors, base -> fit, in readable units."""
    parts = [("attitude", "attitude_rad", np.degrees(1.0), "deg"), ("rate", "angular_velocity_rad_s", np.degrees(1.0),
             "deg/s"), ("velocity", "linear_velocity_m_s", 100.0, "cm/s"), ("position", "position_m", 100.0, "cm")]
    return ", ".join(f"{label} {h[key]['base'] * k:.2f} -> {h[key]['fit'] * k:.2f} {unit}"
                     for label, key, k, unit in parts)


def save_fit_figure(path: Path, result, base_name: str, name: str) -> None:
    """fit.png: held-out velocities measured and predicted (base and fit),
    the parameters against the base's with their 1-sigma bars, and the
    held-out prediction error before and after."""
    import matplotlib.pyplot as plt

    from uuvctl.sim.dynamics import NU

    tr = result.traces
    fig = plt.figure(figsize=(13, 9))
    grid = fig.add_gridspec(3, 3, height_ratios=[1, 1, 1.6])
    labels = ("u [m/s]", "v [m/s]", "w [m/s]", "p [rad/s]", "q [rad/s]", "r [rad/s]")
    for i in range(6):
        ax = fig.add_subplot(grid[i // 3, i % 3])
        k = NU.start + i
        ax.plot(tr["t"], tr["measured"][:, k], color="0.55", linewidth=0.8, label="measured")
        ax.plot(tr["t"], tr["base"][:, k], color="tab:red", linestyle="--", linewidth=1.0, label=base_name)
        ax.plot(tr["t"], tr["fit"][:, k], color="tab:blue", linewidth=1.0, label=name)
        for t0 in tr["window_starts"]:
            ax.axvline(t0, color="0.85", linewidth=0.6)
        ax.set_ylabel(labels[i], fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right")
        if i >= 3:
            ax.set_xlabel("time [s] (held out; each window predicted from its first measured state)", fontsize=7)
    ax = fig.add_subplot(grid[2, :2])
    names = [p.name for p in result.parameters]
    base = np.array([p.base for p in result.parameters])
    scale = np.array([p.scale for p in result.parameters])
    change = (result.values - base) / scale * 100  # % of each parameter's scale
    bars = np.where(result.fitted, result.std / scale * 100, 0.0)
    y = np.arange(len(names))
    ax.errorbar(change[result.fitted], y[result.fitted], xerr=bars[result.fitted], fmt="o", color="tab:blue",
                capsize=2, markersize=4, label=f"{name} (+- 1 sigma)")
    ax.plot(np.zeros((~result.fitted).sum()), y[~result.fitted], "x", color="0.5", label="unexcited: the base's")
    ax.axvline(0.0, color="tab:red", linestyle="--", linewidth=0.8, label=base_name)
    ax.set_yticks(y, [f"{n} ({b:.3g})" for n, b in zip(names, base)], fontsize=7)
    ax.invert_yaxis()
    ax.set_xscale("symlog", linthresh=10.0)  # small changes linear, large ones logarithmic
    ax.set_xlabel(f"fitted minus {base_name}, % of the base's value (or of its scale where that is 0; "
                  "linear within 10 %)", fontsize=8)
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax = fig.add_subplot(grid[2, 2])
    h = result.holdout
    groups = [("attitude", "deg", np.degrees(h["attitude_rad"]["base"]), np.degrees(h["attitude_rad"]["fit"])),
              ("rate", "deg/s", np.degrees(h["angular_velocity_rad_s"]["base"]),
               np.degrees(h["angular_velocity_rad_s"]["fit"])),
              ("velocity", "cm/s", 100 * h["linear_velocity_m_s"]["base"], 100 * h["linear_velocity_m_s"]["fit"]),
              ("position", "cm", 100 * h["position_m"]["base"], 100 * h["position_m"]["fit"])]
    x = np.arange(len(groups))
    ax.bar(x - 0.2, [g[2] for g in groups], 0.4, color="tab:red", label=base_name)
    ax.bar(x + 0.2, [g[3] for g in groups], 0.4, color="tab:blue", label=name)
    ax.set_xticks(x, [f"{g[0]}\n[{g[1]}]" for g in groups], fontsize=8)
    ax.set_title(f"held-out prediction error, RMS ({h['windows']} windows of {h['window_s']:.0f} s)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{name}: fitted from {base_name}; {int(result.fitted.sum())} of {len(names)} parameters "
                 "excited", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
