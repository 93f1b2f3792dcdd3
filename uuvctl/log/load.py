"""Reading logs back for ``uuvctl plot`` and ``uuvctl compare``: the
controller's workbooks (.xlsx) and journals, rosbag2 bags, and demo output
directories, all into one :class:`Log`."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import zipfile
from pathlib import Path

import numpy as np

from uuvctl.base import quaternion as quat
from uuvctl.core import frames
from uuvctl.log.journal import COLUMNS, JOURNAL_SUFFIX, N_NUMERIC, iter_journal

STEP_MIN_DEG = 1.0  # a setpoint change that raises the attitude error by less is not a step
CHANGE_MIN = 1e-9  # |eps~| between ticks: the setpoint changed (above rounding, below any follow)


@dataclasses.dataclass
class Log:
    t: np.ndarray  # s
    x: np.ndarray  # (K, 3) NED
    q: np.ndarray  # (K, 4)
    nu: np.ndarray  # (K, 6)
    x_d: np.ndarray  # (K, 3), NaN where unknown
    q_d: np.ndarray  # (K, 4)
    tau: np.ndarray  # (K, 6)
    source: str
    meta: dict = dataclasses.field(default_factory=dict)

    def last_step(self) -> "Log":
        """From the last step of the attitude setpoint on: one step response.
        A step is a setpoint change that raises the attitude error by more
        than STEP_MIN_DEG; a setpoint that follows the vehicle (a moved stick,
        a capture where it stopped) lowers it or leaves it. Without a step:
        the last change (:meth:`has_step` tells). The response ends where the
        setpoint next changes."""
        start, end, _ = self._step_bounds()
        return dataclasses.replace(self, **{f.name: getattr(self, f.name)[start:end]
                                            for f in dataclasses.fields(self) if f.name not in ("source", "meta")})

    def has_step(self) -> bool:
        """The attitude setpoint stepped at least once (by STEP_MIN_DEG): a
        session flown by stick alone has no step to measure."""
        return self._step_bounds()[2]

    def _step_bounds(self) -> tuple[int, int, bool]:
        with np.errstate(invalid="ignore"):
            # sin(angle / 2) = |eps~|: exact for the tiny rotations of a slow follow.
            jump = np.linalg.norm(quat.error(self.q_d[1:], self.q_d[:-1])[:, 1:], axis=1)
            changes = np.flatnonzero(np.nan_to_num(jump, nan=0.0) > CHANGE_MIN) + 1
            before = np.degrees(quat.error_angle(self.q_d[changes - 1], self.q[changes]))
            after = np.degrees(quat.error_angle(self.q_d[changes], self.q[changes]))
        steps = changes[np.nan_to_num(after - np.nan_to_num(before, nan=0.0), nan=0.0) > STEP_MIN_DEG]
        start = int(steps[-1]) if steps.size else int(changes[-1]) if changes.size else 0
        later = changes[changes > start]
        end = int(later[0]) if later.size else len(self.t)
        return start, end, bool(steps.size)


_NAMES = [c for c, _ in COLUMNS]


def _from_table(values: np.ndarray, source: str, meta: dict) -> Log:
    """``values``: (K, N_NUMERIC) in :data:`COLUMNS` order."""
    idx = {n: i for i, n in enumerate(_NAMES[:N_NUMERIC])}

    def block(first: str, n: int) -> np.ndarray:
        return values[:, idx[first]:idx[first] + n]

    return Log(t=values[:, idx["ros_time"]], x=block("x_n", 3), q=block("q_eta", 4), nu=block("nu_u", 6),
               x_d=block("xd_n", 3), q_d=block("qd_eta", 4), tau=block("tau_X", 6), source=source, meta=meta)


def _meta_near(path: Path) -> dict:
    meta = path.parent / "session.meta.json"
    return json.loads(meta.read_text()) if meta.exists() else {}


def session_parts(path: Path) -> list[Path]:
    """The workbooks of one log in order: ``session.xlsx`` and the numbered
    ones that continue it past a sheet's rows (``session_2.xlsx``, ...)."""
    parts = [path]
    for n in itertools.count(2):
        nxt = path.with_name(f"{path.stem}_{n}.xlsx")
        if not nxt.exists():
            return parts
        parts.append(nxt)


def _table(rows, width: int) -> np.ndarray:
    """Rows (sequences of at least ``width`` values, None or NaN for blank) as
    a float array, built in blocks so that memory stays near the array's own."""
    blocks, block = [], []
    for r in rows:
        block.append([np.nan if v is None else v for v in r[:width]])
        if len(block) == 65536:
            blocks.append(np.array(block, dtype=float).reshape(-1, width))
            block = []
    blocks.append(np.array(block, dtype=float).reshape(-1, width))
    return np.concatenate(blocks)


def load_xlsx(path: Path) -> Log:
    """A controller workbook, and the numbered workbooks that continue it."""
    import openpyxl

    tables = []
    for part in session_parts(path):
        try:
            wb = openpyxl.load_workbook(part, read_only=True)
        except (zipfile.BadZipFile, KeyError, OSError, openpyxl.utils.exceptions.InvalidFileException) as exc:
            raise ValueError(f"{part}: not a readable .xlsx workbook ({exc})") from None
        try:
            rows = wb.active.iter_rows(values_only=True)
            first = next(rows, None)
            if first is None:
                raise ValueError(f"{part}: the workbook is empty (no header row): not a uuvctl log")
            header = [str(h).split(" [")[0] for h in first]
            if header[:N_NUMERIC] != _NAMES[:N_NUMERIC]:
                raise ValueError(f"{part}: not a uuvctl log workbook (unexpected header)")
            tables.append(_table(rows, N_NUMERIC))
        finally:
            wb.close()
    return _from_table(np.concatenate(tables), str(path), _meta_near(path))


def load_journal(path: Path) -> Log:
    return _from_table(_table(iter_journal(path), N_NUMERIC), str(path), _meta_near(path))


def _hold(t_src: np.ndarray, v_src: np.ndarray, t: np.ndarray, width: int) -> np.ndarray:
    """Last value of (t_src, v_src) at each t (zero-order hold); NaN before the first."""
    out = np.full((len(t), width), np.nan)
    if len(t_src):
        i = np.searchsorted(t_src, t, side="right") - 1
        ok = i >= 0
        out[ok] = v_src[i[ok]]
    return out


def load_bag(path: Path, ns: str | None = None, convention: str = "ned") -> Log:
    from rosbags.highlevel import AnyReader

    from uuvctl.log.ros_types import typestore

    odom, held, wrench = [], [], []
    with AnyReader([path], default_typestore=typestore()) as reader:
        vehicles = sorted({c.topic[: -len("odometry")] for c in reader.connections
                           if c.topic.endswith("/odometry")})  # prefixes: "/rov1/", or "/"
        prefix = _pick_vehicle(path, vehicles, ns)
        for conn, stamp, raw in reader.messages():
            # Exactly this vehicle's topics: not another's, nor a deeper namespace's.
            topic = conn.topic[len(prefix):] if conn.topic.startswith(prefix) else None
            if topic == "odometry":
                m = reader.deserialize(raw, conn.msgtype)
                p, o, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
                odom.append([stamp * 1e-9, p.x, p.y, p.z, o.w, o.x, o.y, o.z, tw.linear.x, tw.linear.y,
                             tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z])
            elif topic == "controller/setpoint":
                m = reader.deserialize(raw, conn.msgtype)
                p, o = m.pose.position, m.pose.orientation
                held.append([stamp * 1e-9, p.x, p.y, p.z, o.w, o.x, o.y, o.z])
            elif topic == "desired_wrench":
                m = reader.deserialize(raw, conn.msgtype)
                wrench.append([stamp * 1e-9, m.force.x, m.force.y, m.force.z, m.torque.x, m.torque.y, m.torque.z])
    if not odom:
        raise ValueError(f"{path}: the bag has no odometry")
    return _assemble_topics(np.array(odom), np.array(held).reshape(-1, 8), np.array(wrench).reshape(-1, 7),
                            str(path), convention)


def _assemble_topics(odom: np.ndarray, held: np.ndarray, wrench: np.ndarray, source: str,
                     convention: str = "ned") -> Log:
    """Topics as recorded (in the nodes' ``frame_convention``) to a NED/FRD log."""
    t = odom[:, 0]
    sp = _hold(held[:, 0], held[:, 1:], t, 7)
    x, q, nu, x_d, q_d = odom[:, 1:4], odom[:, 4:8], odom[:, 8:14], sp[:, :3], sp[:, 3:]
    tau = _hold(wrench[:, 0], wrench[:, 1:], t, 6)
    if convention == "enu":
        x, q = frames.pose_enu_to_ned(x, q)
        x_d, q_d = frames.pose_enu_to_ned(x_d, q_d)
        nu, tau = frames.twist_flu_to_frd(nu), frames.wrench_flu_to_frd(tau)
    return Log(t=t, x=x, q=q, nu=nu, x_d=x_d, q_d=q_d, tau=tau, source=source)


def _read_csv(path: Path, width: int) -> np.ndarray:
    with open(path) as fh:
        rows = list(csv.reader(fh))[1:]
    return np.array(rows, dtype=float).reshape(-1, width)


def _pick_vehicle(path: Path, vehicles: list[str], ns: str | None) -> str:
    """The topic prefix ("/rov2/") of the vehicle ``ns`` among ``vehicles``
    (prefixes as found), or of the only one. Several and no ``ns``, or an
    ``ns`` that is not there, is an error naming the vehicles."""
    listed = ", ".join(v.rstrip("/") or "/" for v in vehicles) or "none"
    if ns is None:
        if len(vehicles) > 1:
            raise ValueError(f"{path}: holds several vehicles ({listed}); choose one with --ns")
        if not vehicles:
            raise ValueError(f"{path}: has no odometry")
        return vehicles[0]
    prefix = "/" + ns.strip("/") + "/" if ns.strip("/") else "/"
    if prefix not in vehicles:
        raise ValueError(f"{path}: no vehicle {ns!r} (it has {listed})")
    return prefix


def load_demo(path: Path, ns: str | None = None, convention: str = "ned") -> Log:
    logs = path / "logs"
    found = sorted(f"/{p.name[: -len('_odometry.csv')]}/" for p in logs.glob("*_odometry.csv"))
    if not found:
        raise ValueError(f"{path}: the demo output has no odometry in logs/")
    vehicle = _pick_vehicle(path, found, ns).strip("/")
    return _assemble_topics(_read_csv(logs / f"{vehicle}_odometry.csv", 14),
                            _read_csv(logs / f"{vehicle}_controller_setpoint.csv", 8),
                            _read_csv(logs / f"{vehicle}_desired_wrench.csv", 7), str(path), convention)


def load_log(path: str | Path, convention: str = "ned", ns: str | None = None) -> Log:
    """Any supported log, by what ``path`` is. ``convention`` is the frame
    convention of recorded ROS topics (bags, demo output); the controller's
    own workbooks and journals are always NED/FRD. ``ns`` picks a vehicle
    in a bag or demo output that holds several."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such log: {path}")
    if path.is_dir():
        if (path / "logs").is_dir() and (path / "summary.json").exists():
            return load_demo(path, ns, convention)
        if (path / "metadata.yaml").exists():
            return load_bag(path, ns, convention)
        if (path / "session.xlsx").exists() or (path / f"session{JOURNAL_SUFFIX}").exists():
            if ns is not None:
                raise ValueError(f"{path}: --ns picks a vehicle in a bag or demo output; a controller log is one vehicle's")
            journal = path / f"session{JOURNAL_SUFFIX}"  # the truth while it is there (live, or kept)
            return load_journal(journal) if journal.exists() else load_xlsx(path / "session.xlsx")
        raise ValueError(f"{path}: neither a demo output directory, a rosbag2 bag nor a controller session")
    if path.suffix == ".xlsx" or path.name.endswith(JOURNAL_SUFFIX):
        if ns is not None:
            raise ValueError(f"{path}: --ns picks a vehicle in a bag or demo output; a controller log is one vehicle's")
        log = load_xlsx(path) if path.suffix == ".xlsx" else load_journal(path)
        if not len(log.t):
            raise ValueError(f"{path}: the log has a header but no rows")
        return log
    if path.suffix == ".mcap":
        return load_bag(path.parent, ns, convention)
    raise ValueError(f"{path}: unknown log format (use .xlsx, {JOURNAL_SUFFIX}, a bag or a demo directory)")
