"""``uuvctl plot`` and ``uuvctl compare`` (the realism test of thesis 4.3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core.config import PARAMETERS
from uuvctl.core.control import Gains, Mode
from uuvctl.model.vehicle import Vehicle
from uuvctl.sim import metrics as met
from uuvctl.sim.dynamics import pack
from uuvctl.sim.simulator import Simulator, pd_controller
from uuvctl.app import plots
from uuvctl.log.load import STEP_MIN_DEG, Log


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


def _meta(meta: dict, name: str):
    """A parameter from a log's session.meta.json, else the controller's default."""
    return meta.get(name, PARAMETERS[name][0])


def _meta_gains(meta: dict) -> dict:
    return {"Kx": _meta(meta, "gains.position"), "c": _meta(meta, "gains.attitude"),
            "Kd": _meta(meta, "gains.damping")}


def compare_log(log: Log, vehicle: Vehicle, out: Path, gains: dict | None = None, fmt: str = "png") -> dict:
    """Replay the log's last step through the simulator with ``vehicle``:
    same initial state, setpoint and gains; overlay and difference the metrics."""
    import matplotlib.pyplot as plt

    if not log.has_step():
        raise ValueError(f"the log has no attitude step to replay (none of {STEP_MIN_DEG:g} deg or more: "
                         "the setpoint only followed the vehicle)")
    step = log.last_step()
    ok = np.all(np.isfinite(step.q), axis=1) & np.all(np.isfinite(step.nu), axis=1)
    if ok.sum() < 10:
        raise ValueError("the log has too few rows with a state to compare")
    t, x, q, nu = step.t[ok], step.x[ok], step.q[ok], step.nu[ok]
    q_d = step.q_d[ok][-1]
    x_d = step.x_d[ok][-1] if np.all(np.isfinite(step.x_d[ok][-1])) else x[0]
    g = dict(_meta_gains(log.meta), **(gains or {}))
    mode = Mode(control_z=bool(_meta(log.meta, "linear_control_z")),
                control_xy=bool(_meta(log.meta, "linear_control_xy")))
    period_ms = max(1, int(round(float(np.median(np.diff(t))) * 1000)))
    rate = 1000.0 / period_ms
    sim = Simulator(vehicle, dt=1e-3, control_rate=rate)
    ctl = pd_controller(vehicle, Gains(g["Kx"], g["c"], g["Kd"]), x_d, q_d, mode, control_rate=rate)
    duration = max(period_ms / 1000.0, round((t[-1] - t[0]) * rate) / rate)
    traj = sim.run(ctl, pack(x[0], quat.normalize(q[0]), nu[0]), duration, record_every_step=False)
    measured = met.attitude_metrics(t, q, q_d).as_dict(True)
    simulated = met.attitude_metrics(traj.t, traj.q, q_d).as_dict(True)
    diff = {k: (None if measured[k] is None or simulated[k] is None else simulated[k] - measured[k])
            for k in measured}
    # Pointwise: the rotation between measured and simulated attitude on the log's times.
    sim_q = traj.q[np.clip(np.searchsorted(traj.t, t - t[0] - 1e-9), 0, len(traj.t) - 1)]
    gap = np.degrees(quat.error_angle(q, sim_q))
    doc = {"log": log.source, "vehicle": vehicle.name, "gains": g, "mode": mode.name,
           "control_rate_hz": rate, "measured": measured, "simulated": simulated,
           "difference_simulated_minus_measured": diff,
           "attitude_gap_deg": {"mean": float(gap.mean()), "max": float(gap.max())}}
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.json").write_text(json.dumps(doc, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(9, 4.8))
    for i in range(4):
        ax.plot(t - t[0], q[:, i], color=plots.COLOURS[i], label=f"{plots.COMPONENTS[i]} measured")
        ax.plot(traj.t, traj.q[:, i], color=plots.COLOURS[i], linestyle=":", linewidth=2.0,
                label=f"{plots.COMPONENTS[i]} simulated")
        ax.axhline(q_d[i], color=plots.COLOURS[i], linestyle="--", linewidth=0.8)
    ax.plot([], [], color="grey", linestyle="--", linewidth=0.8, label="setpoint (dashed)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("quaternion")
    ax.set_ylim(-1.05, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=3, fontsize=7, loc="lower right")
    fmt_d = lambda v: "n/a" if v is None else f"{v:+.2f}"  # noqa: E731
    ax.set_title(f"measured vs simulated ({vehicle.name}): rise {fmt_d(diff['rise_time_s'])} s, settling "
                 f"{fmt_d(diff['settling_time_s'])} s, overshoot {fmt_d(diff['overshoot_pct'])} %", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"compare.{fmt}", dpi=110)
    plt.close(fig)
    return doc
