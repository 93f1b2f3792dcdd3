"""``uuvctl plot``: thesis-style figures of a log (a workbook, a journal, a
bag or a demo's output), and what was read from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uuvctl.app import plots
from uuvctl.base import quaternion as quat
from uuvctl.log.load import STEP_MIN_DEG, Log, load_log
from uuvctl.sim import metrics as met


def log_arguments(sub, name: str, text: str, func):
    """The parser of a verb that reads a log (plot, compare)."""
    cmd = sub.add_parser(name, help=text)
    cmd.add_argument("log", type=Path, help=".xlsx workbook, journal, rosbag2 bag or demo output directory")
    cmd.add_argument("--out", type=Path, help="output directory [beside the log]")
    cmd.add_argument("--pdf", action="store_true", help="write PDF instead of PNG")
    cmd.add_argument("--frames", choices=("ned", "enu"), default="ned",
                     help="frame convention of recorded topics (bags, demo output) [%(default)s]")
    cmd.add_argument("--ns", help="the vehicle, in a bag or demo output of several (e.g. /rov2)")
    cmd.set_defaults(func=func, parser=cmd)
    return cmd


def add_parser(sub) -> None:
    log_arguments(sub, "plot", "thesis-style figures of a log", run)


def load_log_arg(args, parser) -> Log:
    """The log of the verb's LOG argument, or the parser's error."""
    try:
        return load_log(args.log, args.frames, args.ns)
    except (OSError, ValueError) as exc:
        parser.error(str(exc))


def out_for(args, suffix: str) -> Path:
    """--out, or a folder beside the log named after it and the verb."""
    if args.out:
        return args.out
    base = args.log if args.log.is_dir() else args.log.parent
    return base / f"{args.log.stem if not args.log.is_dir() else 'log'}_{suffix}"


def run(args, parser) -> int:
    log = load_log_arg(args, parser)
    for line in describe(log):
        print(line)
    for path in plot_log(log, out_for(args, "plots"), "pdf" if args.pdf else "png", say=print):
        print(f"wrote {path}")
    return 0


def step_figures(log: Log) -> dict:
    """Attitude step metrics of the log's last step (JSON-ready, degrees);
    empty for a log without a step (flown by stick alone)."""
    if not log.has_step():
        return {}
    step = log.last_step()
    ok = np.all(np.isfinite(step.q), axis=1) & np.all(np.isfinite(step.q_d), axis=1)
    if ok.sum() < 3:
        return {}
    try:
        return met.attitude_metrics(step.t[ok], step.q[ok], step.q_d[ok][-1]).as_dict(True)
    except ValueError:  # the vehicle sits on the setpoint: no step to measure
        return {}


def describe(log: Log) -> list[str]:
    """What was read: the rows and their span, and the step that plot and
    compare measure (its time from the log's start, its size, its window)."""
    span = float(log.t[-1] - log.t[0]) if len(log.t) else 0.0
    lines = [f"read {log.source}: {len(log.t)} rows over {span:.2f} s"]
    has_state = np.isfinite(log.q).all(axis=1)
    if not has_state.any():
        return lines + ["no state in the log (no odometry arrived): there is no attitude or position to draw"]
    step = log.last_step()
    ok = np.isfinite(step.q).all(axis=1) & np.isfinite(step.q_d).all(axis=1)
    if ok.sum() < 3:
        return lines + ["no attitude setpoint in the log: no step to measure"]
    if not log.has_step():
        return lines + [f"no attitude step in the log (the setpoint never jumped by {STEP_MIN_DEG:g} deg or more; "
                        "it only followed the vehicle, as a stick and its captures make it): no step to measure"]
    size = float(np.degrees(quat.error_angle(step.q_d[ok][-1], step.q[ok][0])))
    start, window = float(step.t[0] - log.t[0]), float(step.t[-1] - step.t[0])
    return lines + [f"last attitude step: at t = {start:.2f} s, {size:.1f} deg, measured over {window:.2f} s "
                    f"(up to the setpoint's next change)"]


def plot_log(log: Log, out: Path, fmt: str = "png", say=lambda text: None) -> list[Path]:
    """The thesis' figures for one log: quaternions (figs. 4.1-4.6), position
    in 2D and 3D (fig. 4.7) and tau against time. A log without state (pure
    teleoperation without an estimator) gets tau only; ``say`` is told why."""
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    t = log.t - log.t[0]
    written = []
    if np.isfinite(log.q).all(axis=1).any():
        figures = step_figures(log)
        name = Path(log.source).name
        title = plots.metrics_title(name + " (last step)", figures) if figures else name
        path = out / f"quaternion.{fmt}"
        plots.save_quaternion_response(path, t, log.q, log.q_d, title)
        written.append(path)
        path = out / f"position.{fmt}"
        plots.save_path(path, log.x, log.x_d if np.isfinite(log.x_d).any() else None, name)
        written.append(path)
    else:
        say("skipped the quaternion and position figures: the log has no state")
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, name in enumerate("XYZ"):
        axes[0].plot(t, log.tau[:, i], label=name)
    for i, name in enumerate("KMN"):
        axes[1].plot(t, log.tau[:, 3 + i], label=name)
    axes[0].set_ylabel("force [N]")
    axes[1].set_ylabel("torque [N m]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(ncol=3, fontsize=8)
    axes[0].set_title(f"tau, {Path(log.source).name}", fontsize=9)
    fig.tight_layout()
    path = out / f"tau.{fmt}"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written

