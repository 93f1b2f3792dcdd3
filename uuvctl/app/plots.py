"""Thesis-style figures (figs. 4.1-4.6): quaternion components against time,
with the setpoint dashed in the same colour."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COMPONENTS = (r"$\eta$", r"$\epsilon_1$", r"$\epsilon_2$", r"$\epsilon_3$")
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def metrics_title(name: str, metrics: dict) -> str:
    """One-line title with the step metrics (values may be None)."""
    fmt = lambda v, f: "n/a" if v is None else format(v, f)  # noqa: E731
    sse = metrics.get("steady_state_error_deg")
    unit = "deg"
    if sse is None and "steady_state_error_m" in metrics:
        sse, unit = metrics["steady_state_error_m"], "m"
    return (
        f"{name}: rise {fmt(metrics.get('rise_time_s'), '.2f')} s, "
        f"overshoot {fmt(metrics.get('overshoot_pct'), '.1f')} %, "
        f"settling {fmt(metrics.get('settling_time_s'), '.2f')} s, "
        f"ss error {fmt(sse, '.2g')} {unit}"
    )


def on_setpoint_hemisphere(q, q_d) -> np.ndarray:
    """q with each sample's sign chosen so that q . q_d >= 0: q and -q are
    one rotation, and a response that converges to -q_d (roll and pitch to
    -0.707 under a +0.707 setpoint) would look like a failure."""
    q = np.array(q, dtype=float)
    q_d = np.broadcast_to(np.asarray(q_d, dtype=float), q.shape)
    flip = np.einsum("ij,ij->i", q, q_d) < 0
    q[flip] *= -1.0
    return q


def quaternion_axes(ax, t, q, q_d, title: str = "") -> None:
    """Draw q(t) solid and q_d dashed on ``ax``. ``q_d`` is (4,) or (K, 4);
    q is drawn on the setpoint's hemisphere (the same rotation)."""
    q_d = np.broadcast_to(np.asarray(q_d, dtype=float), np.shape(q))
    q = on_setpoint_hemisphere(q, q_d)
    for i in range(4):
        ax.plot(t, q[:, i], color=COLOURS[i], label=COMPONENTS[i])
        # Above the response (zorder), so a reached setpoint is not hidden under it; each
        # component's dashes are offset, so setpoints of equal value interleave their colours.
        ax.plot(t, q_d[:, i], color=COLOURS[i], linestyle=(3 * i, (3, 9)), linewidth=1.4, zorder=3)
    ax.plot([], [], color="grey", linestyle="--", label="setpoint")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("quaternion")
    ax.set_ylim(-1.05, 1.05)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)


def save_quaternion_response(path: Path, t, q, q_d, title: str) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.5))
    quaternion_axes(ax, t, q, q_d, title)
    ax.legend(loc="lower right", ncol=5, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


POSITION_LABELS = ("north x [m]", "east y [m]", "depth z [m]")


def save_position_response(path: Path, t, x, x_d, title: str, q=None, q_d=None, attitude_title: str = "") -> None:
    """A position step: north, east and depth against time, each with its
    setpoint dashed (drawn above the response, so a reached setpoint stays
    visible), and the quaternion below when the step also rotates."""
    rows = 2 if q is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3.6 * rows + 0.6), squeeze=False)
    ax = axes[0, 0]
    x_d = np.broadcast_to(np.asarray(x_d, dtype=float), np.shape(x))
    for i in range(3):
        ax.plot(t, x[:, i], color=COLOURS[i + 1], label=POSITION_LABELS[i])
        ax.plot(t, x_d[:, i], color=COLOURS[i + 1], linestyle="--", linewidth=1.2, zorder=3)
    ax.plot([], [], color="grey", linestyle="--", label="setpoint (dashed)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position [m] (NED)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=9)
    if q is not None:
        quaternion_axes(axes[1, 0], t, q, q_d, attitude_title)
        axes[1, 0].legend(loc="lower right", ncol=5, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def save_response_grid(path: Path, panels: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """Several responses side by side; ``panels`` holds (title, t, q, q_d)."""
    cols = min(4, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax, (title, t, q, q_d) in zip(axes.flat, panels):
        quaternion_axes(ax, t, q, q_d, "\n".join(textwrap.wrap(title, 42)))
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    axes.flat[0].legend(loc="lower left", ncol=2, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_table(path: Path, header: list[str], rows: list[list[str]], title: str) -> None:
    """A table rendered as an image (for READMEs and reports)."""
    fig, ax = plt.subplots(figsize=(1.9 * len(header), 0.32 * (len(rows) + 3)))
    ax.axis("off")
    table = ax.table(cellText=rows, colLabels=header, loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    table.scale(1.0, 1.3)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _start_end(ax, *coords) -> None:
    """Mark where the vehicle started and ended, so a vehicle that did not
    move (its path a single point) still shows in every view."""
    known = np.all(np.isfinite(np.column_stack(coords)), axis=1)
    if known.any():
        first, last = np.flatnonzero(known)[[0, -1]]
        ax.plot(*[[c[first]] for c in coords], marker="o", color="tab:green", linestyle="none", label="start")
        ax.plot(*[[c[last]] for c in coords], marker="x", color="tab:red", linestyle="none", markersize=8,
                label="end")


def save_track(path: Path, t: np.ndarray, x: np.ndarray, planned: np.ndarray, title: str) -> None:
    """A mission's track: the top view (north up) with the planned path
    dashed, and the depth against time with the planned depths' range."""
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1.2, 1]})
    top.plot(planned[:, 1], planned[:, 0], "--", color="0.5", label="planned", zorder=3)
    top.plot(x[:, 1], x[:, 0], label="vehicle")
    _start_end(top, x[:, 1], x[:, 0])
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.axis("equal")
    top.grid(True, alpha=0.3)
    top.legend(fontsize=8)
    side.plot(t, x[:, 2], label="vehicle")
    for depth in sorted(set(np.round(planned[1:, 2], 6))):
        side.axhline(depth, ls="--", color="0.5", lw=0.8)
    side.invert_yaxis()
    side.set_xlabel("t [s]")
    side.set_ylabel("depth [m]")
    side.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_path(path: Path, x: np.ndarray, x_d: np.ndarray | None, title: str) -> None:
    """Trajectory in 2D (north-east, and depth) and 3D, as thesis fig. 4.7.
    ``x`` (K, 3) NED positions; ``x_d`` the setpoints (K, 3) or None. The
    setpoint is dashed and drawn above the path, so a path that follows it
    exactly does not hide it."""
    from matplotlib.ticker import MaxNLocator

    fig = plt.figure(figsize=(13, 4.6))
    ax = fig.add_subplot(1, 3, 1)
    ax.plot(x[:, 1], x[:, 0], label="vehicle")
    if x_d is not None:
        ax.plot(x_d[:, 1], x_d[:, 0], "--", label="setpoint (dashed)", zorder=3)
    _start_end(ax, x[:, 1], x[:, 0])
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title("2D (top view)", fontsize=9)
    ax.axis("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax = fig.add_subplot(1, 3, 2)
    ax.plot(x[:, 0], x[:, 2], label="vehicle")
    if x_d is not None:
        ax.plot(x_d[:, 0], x_d[:, 2], "--", label="setpoint", zorder=3)
    _start_end(ax, x[:, 0], x[:, 2])
    ax.invert_yaxis()
    ax.set_xlabel("north [m]")
    ax.set_ylabel("depth [m]")
    ax.set_title("2D (side view)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax = fig.add_subplot(1, 3, 3, projection="3d")
    ax.plot(x[:, 0], x[:, 1], x[:, 2], label="vehicle")
    if x_d is not None:
        ax.plot(x_d[:, 0], x_d[:, 1], x_d[:, 2], "--", label="setpoint", zorder=3)
    _start_end(ax, x[:, 0], x[:, 1], x[:, 2])
    ax.invert_zaxis()
    for setter, col in ((ax.set_xlim, 0), (ax.set_ylim, 1)):  # no zoom onto millimetre wiggles
        known = x[np.isfinite(x[:, col]), col]  # no position before the first state estimate
        if known.size:
            mid, half = (known.max() + known.min()) / 2, max(np.ptp(known) / 2, 1.0)
            setter(mid - half, mid + half)
    # Few ticks, none at the ends: the north and east labels otherwise collide at their shared corner.
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4, prune="both"))
    ax.tick_params(labelsize=7, pad=1)
    ax.set_box_aspect(None, zoom=0.88)  # room for the depth label inside the figure
    ax.set_xlabel("north [m]", labelpad=2)
    ax.set_ylabel("east [m]", labelpad=2)
    ax.set_zlabel("depth [m]", labelpad=2)
    ax.set_title("3D", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The units of the law's gains (Kd: linear and angular DOFs), for figures and tables.
GAIN_UNITS = {"Kx": "N/m", "c": "N m", "Kd": "N s/m, N m s/rad"}
GAIN_LABELS = {name: f"{name} [{unit}]" for name, unit in GAIN_UNITS.items()}


def save_gain_map(path: Path, c_values, kd_values, settling: np.ndarray, best: tuple[int, int] | None,
                  title: str, row_name: str = "c", blank_note: str = "") -> None:
    """Settling time over the (c, Kd) grid (or another gain, ``row_name``,
    against Kd); blank where the bounds are not met (``blank_note`` says so
    under the map)."""
    fig, ax = plt.subplots(figsize=(7, 5))
    masked = np.ma.masked_invalid(np.asarray(settling, dtype=float))
    mesh = ax.pcolormesh(np.arange(len(kd_values) + 1), np.arange(len(c_values) + 1), masked, cmap="viridis_r")
    fig.colorbar(mesh, ax=ax, label="2 % settling time [s]")
    ax.set_xticks(np.arange(len(kd_values)) + 0.5, [f"{v:g}" for v in kd_values], fontsize=7)
    ax.set_yticks(np.arange(len(c_values)) + 0.5, [f"{v:g}" for v in c_values], fontsize=7)
    ax.set_xlabel(GAIN_LABELS["Kd"] + (f"\n{blank_note}" if blank_note else ""))
    ax.set_ylabel(GAIN_LABELS.get(row_name, row_name))
    if best is not None:
        ax.plot(best[1] + 0.5, best[0] + 0.5, marker="*", color="red", markersize=14, label="pick")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_title("\n".join(textwrap.wrap(title, 80)), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def save_robust(path: Path, nominal_cost, robust_cost, title: str) -> None:
    """The cost's distribution over the samples for the nominal-best and the
    robust-best gains, side by side (a box plot over a strip of the samples)."""
    fig, ax = plt.subplots(figsize=(7, 5))
    data = [np.asarray(nominal_cost, dtype=float), np.asarray(robust_cost, dtype=float)]
    ax.boxplot(data, whis=(5, 95), showfliers=False)
    rng = np.random.default_rng(0)  # the strip's jitter only
    for i, d in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.15, 0.15, len(d)), d, ".", alpha=0.35, color=COLOURS[i - 1])
    ax.set_xticks([1, 2], ["nominal-best gains", "robust-best gains"])
    ax.set_ylabel("cost summed over the scenarios, s (box: 25-75 %, whiskers 5-95 %)")
    ax.set_title("\n".join(textwrap.wrap(title, 70)), fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
