"""The studio's plan view: a plan's trajectory (and an execution's measured motion) as data for the
animation, the path in the (theta_a, theta_s) plane (thesis Fig 6.12) with a cursor, and the ligament
loads along the path (the model's f_static over the planned poses)."""
from __future__ import annotations

import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from anklecore.errors import AnkleRehabError, DataFileError


@dataclass(frozen=True)
class PlanReplay:
    path: str
    t: np.ndarray  # (n,) s
    q: np.ndarray  # (n, 2) rad, planned
    q_initial: np.ndarray | None  # (k, 2) the initial key-point path (None: not recorded)
    tension_max_N: np.ndarray  # (n,) the largest ligament tension along the plan
    tension_names: tuple[str, ...]
    exercise: str
    measured_t: np.ndarray | None = None
    measured_q: np.ndarray | None = None
    measured_tension_max_N: np.ndarray | None = None
    execution: str | None = None

    @classmethod
    def from_plan(cls, path, model, n_max: int = 600) -> "PlanReplay":
        from plans.format import load_plan

        if not str(path).strip():
            raise AnkleRehabError("studio: no plan file given")
        plan = load_plan(path)
        traj = plan["trajectory"]
        t = np.asarray(traj["time_s"], float)
        q = np.asarray(traj["q_rad"], float)
        step = max(1, len(t) // n_max)  # the animation needs a few hundred samples, not every 3 ms
        t, q = np.append(t[::step], t[-1]) if t[::step][-1] != t[-1] else t[::step], \
            np.vstack([q[::step], q[-1:]]) if t[::step][-1] != t[-1] else q[::step]
        stats = (plan.get("provenance") or {}).get("solver") or {}
        initial = stats.get("keypoints_initial_rad")
        q_initial = np.asarray(initial, float) if initial is not None else None
        tension = cls._tensions(model, q)
        ex = plan.get("exercise", {})
        return cls(str(path), t, q, q_initial, tension.max(axis=0) if len(tension) else np.zeros(len(t)),
                   tuple(model.ligament_names), f"{ex.get('type', '?')} ({ex.get('method', '?')})")

    @staticmethod
    def _tensions(model, q) -> np.ndarray:
        q = np.clip(q, model.q_lower, model.q_upper)
        f = model.f_static.map(len(q))
        return np.asarray(f(q.T, model.p_nominal)[0])  # (n_lig, n)

    def with_execution(self, folder, model=None) -> "PlanReplay":
        """The execution folder of ``anklerehab execute --sim --out DIR`` (log.npz): its measured joint
        angles over time, and the ligament tensions it logged."""
        folder = Path(folder)
        log_file = folder / "log.npz"
        if not log_file.is_file():
            raise DataFileError(f"{folder}: no log.npz (not an 'anklerehab execute --out' folder)")
        try:
            with np.load(log_file) as data:
                log = {k: np.asarray(data[k]) for k in data.files}
        except (OSError, ValueError) as exc:
            raise DataFileError(f"{log_file}: not a readable log ({exc})") from None
        t_key = next((k for k in ("t", "time_s", "time") if k in log), None)
        # the joint angles the controller estimated from the robot's measurements (the plant's truth if absent)
        q_key = next((k for k in ("foot_q_est", "foot_q_true") if k in log), None)
        if t_key is None or q_key is None:
            raise DataFileError(f"{log_file}: fields 't' and 'foot_q_est' missing; has {sorted(log)}")
        t, q = log[t_key].ravel(), log[q_key].reshape(len(log[t_key].ravel()), -1)[:, :2]
        lig_key = next((k for k in ("ligament_tension", "ligament_tension_true") if k in log), None)
        tension = None
        if lig_key is not None:
            tl = np.asarray(log[lig_key], float).reshape(len(t), -1)
            tension = tl.max(axis=1)
        return replace(self, measured_t=t, measured_q=q, measured_tension_max_N=tension, execution=str(folder))

    def q_at(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.t, self.q[:, j]) for j in range(2)])

    def describe(self) -> str:
        text = (f"plan {self.path}: {self.exercise}, {self.t[-1]:.2f} s, end pose "
                f"({np.rad2deg(self.q[-1, 0]):.1f}, {np.rad2deg(self.q[-1, 1]):.1f}) deg; "
                f"largest ligament tension {self.tension_max_N.max():.1f} N")
        if self.execution:
            err = self.tracking_error_deg()
            text += f"\n\nexecution {self.execution}: RMS tracking error {err:.3f} deg"
        return text

    def tracking_error_deg(self) -> float:
        qp = np.column_stack([np.interp(self.measured_t, self.t, self.q[:, j]) for j in range(2)])
        return float(np.rad2deg(np.sqrt(np.mean(np.sum((self.measured_q - qp) ** 2, axis=1)))))

    def load_series(self):
        if self.measured_tension_max_N is None:
            return (self.t, self.tension_max_N)
        return (self.t, self.tension_max_N, np.interp(self.t, self.measured_t, self.measured_tension_max_N))

    def load_series_labels(self):
        series = [{"label": "t (s)"}, {"label": "planned: max ligament tension (N)", "stroke": "#c03030", "width": 2}]
        if self.measured_tension_max_N is not None:
            series.append({"label": "measured (N)", "stroke": "#3050c0", "width": 2})
        return tuple(series)

    def path_image(self, t: float, size=(420, 330)) -> np.ndarray:
        """The (theta_a, theta_s) plane: initial and optimal paths, the measured one, the cursor at t."""
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
        ax = fig.add_subplot()
        deg = np.rad2deg
        if self.q_initial is not None:
            ax.plot(deg(self.q_initial[:, 0]), deg(self.q_initial[:, 1]), "--o", color="0.5", ms=3, label="initial")
        else:
            ax.plot(deg(self.q[[0, -1], 0]), deg(self.q[[0, -1], 1]), "--", color="0.5", label="straight line")
        ax.plot(deg(self.q[:, 0]), deg(self.q[:, 1]), "-", color="#c03030", lw=2, label="optimal (plan)")
        if self.measured_q is not None:
            ax.plot(deg(self.measured_q[:, 0]), deg(self.measured_q[:, 1]), "-", color="#3050c0", lw=1, label="measured")
        c = self.q_at(t)
        ax.plot([deg(c[0])], [deg(c[1])], "ko", ms=8)
        ax.set_xlabel("theta_a (deg, + PF)")
        ax.set_ylabel("theta_s (deg, + INV)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
        fig.tight_layout()
        buf = io.BytesIO()
        fig.canvas.print_figure(buf, format="rgba", dpi=100)
        w, h = fig.canvas.get_width_height()
        return np.frombuffer(buf.getvalue(), np.uint8).reshape(h, w, 4)[:, :, :3].copy()
