"""The studio's web application: a viser scene and GUI on top of :class:`StudioSession`, behind the
token gate (:mod:`anklerehab.studio.gate`).

Scene: the Exudyn model's bodies (``biomech.exudyn_model.ExudynFoot``: ground = shank with tibia and
fibula, talus, foot with foot and toes, each with its bone meshes as Exudyn graphics) as viser frames
posed at (theta_a, theta_s) by the model's kinematics; the force elements as line segments coloured
by their static tension; the ankle and subtalar axes; the interaction point. G is the scene frame
(x medial, y anterior, z inferior: the viewer's up is -z).

Tabs: Model (pose sliders, knee angle, the panel of every element's length, moment arms and tension),
Edit (an element's points as drag handles in the frame of their body at neutral, snapped to the bone,
live curves, checks, undo, save), Plan (a plan animated, its path in the (theta_a, theta_s) plane,
ligament loads; an execution folder's measured motion against the plan).
"""
from __future__ import annotations

import contextlib
import io
import logging
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError

log = logging.getLogger(__name__)

BONE_COLORS = {"tibia": (176, 160, 130), "fibula": (160, 140, 110), "talus": (200, 150, 100),
               "foot": (190, 170, 135), "toes": (190, 170, 135)}
BODY_OF_BONE = {"tibia": "shank", "fibula": "shank", "talus": "talus", "foot": "foot", "toes": "foot"}
LIGAMENT_COLD, LIGAMENT_HOT = np.array([70, 110, 220]), np.array([230, 30, 30])
MUSCLE_COLD, MUSCLE_HOT = np.array([150, 150, 150]), np.array([200, 120, 0])
CAMERA = {"position": (-0.25, 0.16, -0.05), "look_at": (0.0, 0.085, 0.035), "up": (0.0, 0.0, -1.0)}


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (viser's frame orientation)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def tension_colour(t: float, cap: float, cold, hot) -> np.ndarray:
    """Colour of an element at tension t (N): cold when slack, hot at the force cap."""
    s = float(np.clip(t / cap, 0.0, 1.0)) ** 0.5 if cap > 0 else 0.0
    return (1 - s) * cold + s * hot


class Studio:
    """The running studio. ``start()`` serves it; ``url`` has the token; ``stop()`` ends it."""

    def __init__(self, session, *, plan_file=None, execution_dir=None, save_file=None, port: int = 0):
        self.session = session
        self.plan_file = plan_file
        self.execution_dir = execution_dir
        self.save_file = save_file if save_file is not None else session.attachments_file
        self.requested_port = port
        self.lock = threading.RLock()
        self.q = np.zeros(2)
        self.selected: str | None = None
        self._loaded_curves = None  # (element, Curves) as first shown: the dashed reference
        self._dragging = False
        self.drag_points: np.ndarray | None = None  # the selected element's points while dragged (G at neutral)
        self.latencies_s: list[float] = []  # per drag update: snap + curves + GUI push
        self.server = None
        self.gate = None
        self.plan = None

    # ---- life cycle ------------------------------------------------------------------------------------
    def start(self) -> "Studio":
        try:
            import viser
        except ImportError:
            raise AnkleRehabError("studio: the viser package is missing; install the studio extra: "
                                  "pip install 'anklerehab[studio]'") from None
        from anklerehab.studio.gate import TokenGate, guard_viewer_server

        guard_viewer_server()     # viser's internal port answers only requests forwarded by the gate
        self.viser = viser
        # viser prints its own (internal, tokenless) address to stdout: not for the user, who gets the gate's
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host="127.0.0.1", port=0, label="anklerehab studio", verbose=False)
        self.gate = TokenGate(self.server.get_port(), self.requested_port).start()
        self.server.scene.set_up_direction("-z")
        # no image-based lighting and no shadows: preparing an HDRI environment map blocks a software
        # WebGL renderer (headless chromium, remote desktops) for tens of seconds; direct lights suffice
        self.server.scene.configure_environment_map(hdri=None)
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self._build_scene()
        self._build_gui()
        self.server.on_client_connect(self._on_connect)
        self.set_pose(0.0, 0.0)
        if self.plan_file is not None:
            self.load_plan(self.plan_file)
        if self.execution_dir is not None:
            self.load_execution(self.execution_dir)
        return self

    @property
    def url(self) -> str:
        return self.gate.url

    def stop(self) -> None:
        if self.gate is not None:
            self.gate.stop()
        if self.server is not None:
            self.server.stop()

    def _on_connect(self, client) -> None:
        client.camera.position = CAMERA["position"]
        client.camera.look_at = CAMERA["look_at"]
        client.camera.up_direction = CAMERA["up"]

    # ---- scene -------------------------------------------------------------------------------------------
    def _build_scene(self) -> None:
        """The Exudyn model's bodies with their meshes (ExudynFoot's graphics data, body frame)."""
        from biomech.exudyn_model import ExudynFoot

        s = self.session
        foot = ExudynFoot(s.model, anatomy=s.anatomy, graphics=True)
        self.exudyn_foot = foot
        origins = {"shank": np.zeros(3), "talus": np.asarray(foot.talus_ref_G), "foot": np.asarray(foot.foot_ref_G)}
        scene = self.server.scene
        self.frames = {b: scene.add_frame(f"/{b}", show_axes=False) for b in ("shank", "talus", "foot")}
        for bone, g in foot.graphics.items():
            body = BODY_OF_BONE[bone]
            vertices = np.asarray(g["points"], float).reshape(-1, 3) + origins[body]  # G at neutral
            faces = np.asarray(g["triangles"], np.int32).reshape(-1, 3)
            scene.add_mesh_simple(f"/{body}/{bone}", vertices=vertices, faces=faces, color=BONE_COLORS[bone],
                                  opacity=0.6 if bone in ("tibia", "fibula") else 1.0, flat_shading=False,
                                  cast_shadow=False, receive_shadow=False)
        axes = s.model.axes
        for name, body, point, axis, colour in (("ankle", "shank", axes.point_ankle_G, axes.axis_ankle_G, (200, 0, 200)),
                                                ("subtalar", "talus", axes.point_subtalar_G, axes.axis_subtalar_G, (0, 160, 0))):
            p, a = np.asarray(point, float), np.asarray(axis, float)
            scene.add_line_segments(f"/{body}/axis_{name}", points=np.array([[p - 0.07 * a, p + 0.07 * a]]),
                                    colors=np.array(colour, np.uint8), thickness=3.0,
                                    thickness_units="screen")
        scene.add_icosphere("/foot/interaction_point", radius=0.005, color=(20, 20, 20),
                            position=tuple(np.asarray(s.model.x_E0, float)))
        scene.add_box("/foot/footplate", dimensions=(0.12, 0.26, 0.006), color=(90, 90, 110), opacity=0.35,
                      position=tuple(np.asarray(s.model.x_E0, float) + np.array([0.0, 0.03, 0.004])))
        # the 4-link platform (robot_interface.platform, Table 3.5) in G: robot frame less its nominal centre
        # of rotation, which sits at the ankle; the end effector turns with the foot strapped to it
        from robot_interface.platform import default_platform

        g = default_platform().data.geometry
        self._base_G = np.asarray(g.base_points, float) - np.asarray(g.centre, float)
        self._ee_G0 = np.asarray(g.platform_points, float) - np.asarray(g.centre, float)
        self.platform_handle = None
        q = ca.SX.sym("q", 2)
        zero = ca.DM.zeros(3)
        self._f_body = ca.Function("body_poses", [q], [axes.R_G_talus(q), axes.transform_point_talus(q, zero),
                                                       axes.R_G_foot(q), axes.transform_point_foot(q, zero)])
        self.elements_handle = None

    def body_transforms(self, q) -> dict:
        """body -> (R, t): a body point at x0 (G at neutral) is at R x0 + t at pose q."""
        Rt, tt, Rf, tf = (np.asarray(v, float) for v in self._f_body(q))
        return {"shank": (np.eye(3), np.zeros(3)), "talus": (Rt, tt.ravel()), "foot": (Rf, tf.ravel())}

    def _pose_scene(self, q, tensions: dict) -> None:
        T = self.body_transforms(q)
        for body in ("talus", "foot"):
            R, t = T[body]
            self.frames[body].wxyz = _quat_wxyz(R)
            self.frames[body].position = t
        cap = float(self.session.model.constants.force_cap_N)
        segs, cols = [], []
        for pth in self.session.model.paths:
            pts0 = (self.drag_points if pth.name == self.selected and self.drag_points is not None
                    else np.asarray(pth.points_G0))
            pts = np.array([T[b][0] @ x + T[b][1] for b, x in zip(pth.bodies, pts0)])
            if pth.kind == "ligament":
                c = tension_colour(tensions.get(pth.name, 0.0), cap, LIGAMENT_COLD, LIGAMENT_HOT)
            else:
                c = tension_colour(tensions.get(pth.name, 0.0), 200.0, MUSCLE_COLD, MUSCLE_HOT)
            for a, b in zip(pts[:-1], pts[1:]):
                segs.append([a, b])
                cols.append([c, c])
        self._pose_platform(T["foot"][0])
        points, colours = np.array(segs), np.array(cols, np.uint8)
        if self.elements_handle is None:
            self.elements_handle = self.server.scene.add_line_segments("/elements", points=points, colors=colours,
                                                                      thickness=3.0, thickness_units="screen")
        else:
            self.elements_handle.points = points
            self.elements_handle.colors = colours

    def platform_segments(self, R_G_foot) -> np.ndarray:
        """The platform's line segments (k x 2 x 3, m, G) with the end effector at the foot's rotation:
        the four links base -> end-effector joint, the end-effector and the base outlines."""
        ee = self._ee_G0 @ np.asarray(R_G_foot, float).T
        order = [0, 2, 3, 1]                       # around the polygon (as robot picture draws it)
        links = [[b, e] for b, e in zip(self._base_G, ee)]
        plate = [[ee[order[i]], ee[order[(i + 1) % 4]]] for i in range(4)]
        base = [[self._base_G[order[i]], self._base_G[order[(i + 1) % 4]]] for i in range(4)]
        return np.array(links + plate + base)

    def _pose_platform(self, R_G_foot) -> None:
        segs = self.platform_segments(R_G_foot)
        colours = np.array([[(90, 90, 90)] * 2] * 4 + [[(40, 70, 160)] * 2] * 4 + [[(150, 150, 150)] * 2] * 4, np.uint8)
        if self.platform_handle is None:
            self.platform_handle = self.server.scene.add_line_segments("/platform", points=segs, colors=colours,
                                                                       thickness=5.0, thickness_units="screen")
        else:
            self.platform_handle.points = segs

    # ---- GUI ---------------------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        s = self.session
        m = s.model
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        tabs = gui.add_tab_group()
        # -- model view
        with tabs.add_tab("Model"):
            lo, hi = np.rad2deg(m.q_lower), np.rad2deg(m.q_upper)
            self.ankle = gui.add_slider("ankle theta_a (deg, + PF)", float(lo[0]), float(hi[0]), 0.5, 0.0)
            self.subtalar = gui.add_slider("subtalar theta_s (deg, + INV)", float(lo[1]), float(hi[1]), 0.5, 0.0)
            self.knee = gui.add_slider("knee (deg flexion)", 0.0, 120.0, 5.0, float(s.knee_deg_used),
                                       hint="rebuilds the model (the gastrocnemius crosses the knee)")
            self.pose_text = gui.add_markdown("")
            self.panel = gui.add_markdown("")
            self.ankle.on_update(lambda _: self._slider_pose())
            self.subtalar.on_update(lambda _: self._slider_pose())
            self.knee.on_update(lambda _: self._knee_changed())
        # -- attachment editing
        with tabs.add_tab("Edit"):
            names = [p.name for p in m.paths]
            self.element = gui.add_dropdown("element", tuple(names), initial_value="CFL" if "CFL" in names else names[0])
            self.edit_status = gui.add_markdown("")
            self.sweep = gui.add_dropdown("curves over", ("ankle", "subtalar"), initial_value="ankle",
                                          hint="the ankle sweep at theta_s = 0, the subtalar sweep at theta_a = 0")
            self.plots = {}
            for key, title in (("L", "length (mm)"), ("R", "moment arm about the swept joint (mm)"),
                               ("F", "tension (N)"), ("P", "passive resistive moment of the model (N m)")):
                self.plots[key] = gui.add_uplot(
                    data=(np.rad2deg(s.ankle_grid), np.zeros(len(s.ankle_grid)), np.zeros(len(s.ankle_grid))),
                    series=({"label": "angle (deg)"}, {"label": "edited", "stroke": "#c03030", "width": 2},
                            {"label": "as loaded", "stroke": "#909090", "width": 1, "dash": [4, 4]}),
                    scales={"x": {"time": False}}, axes=({"label": "swept angle (deg)"}, {}),
                    title=title, aspect=2.2)
            self.sweep.on_update(lambda _: self._refresh_element())
            self.checks = gui.add_markdown("")
            self.undo_button = gui.add_button("Undo", disabled=True)
            self.save_path = gui.add_text("save to", initial_value="" if self.save_file is None else str(self.save_file))
            self.save_button = gui.add_button("Save")
            self.save_status = gui.add_markdown("")
            self.element.on_update(lambda _: self.select(self.element.value))
            self.undo_button.on_click(lambda _: self.undo())
            self.save_button.on_click(lambda _: self._save_clicked())
        # -- plan view
        with tabs.add_tab("Plan"):
            self.plan_path = gui.add_text("plan JSON", initial_value="" if self.plan_file is None else str(self.plan_file))
            self.plan_load = gui.add_button("Load plan")
            self.exec_path = gui.add_text("execution folder",
                                          initial_value="" if self.execution_dir is None else str(self.execution_dir))
            self.exec_load = gui.add_button("Load execution")
            self.plan_time = gui.add_slider("time (s)", 0.0, 1.0, 0.01, 0.0, disabled=True)
            self.plan_play = gui.add_checkbox("play", False)
            self.plan_status = gui.add_markdown("no plan loaded")
            self.plan_image = gui.add_image(np.full((10, 10, 3), 255, np.uint8), label="path (theta_a, theta_s)")
            self.plan_loads = gui.add_uplot(
                data=(np.zeros(2), np.zeros(2)), series=({"label": "t (s)"}, {"label": "max ligament tension (N)",
                                                                                "stroke": "#c03030", "width": 2}),
                title="ligament load along the path", aspect=2.2)
            self.plan_load.on_click(lambda _: self._load_plan_clicked())
            self.exec_load.on_click(lambda _: self._load_execution_clicked())
            self.plan_time.on_update(lambda _: self._plan_time_changed())
        self._player = threading.Thread(target=self._play_loop, name="studio-player", daemon=True)
        self._player.start()
        self.select(self.element.value)

    # ---- model view -------------------------------------------------------------------------------------
    def _slider_pose(self) -> None:
        try:
            self.set_pose(self.ankle.value, self.subtalar.value)
        except AnkleRehabError as exc:
            self.pose_text.content = f"**{exc}**"

    def set_pose(self, ankle_deg: float, subtalar_deg: float) -> dict:
        """Pose the model at (ankle, subtalar) in degrees and refresh the scene and the panel."""
        with self.lock:
            s = self.session
            q = s.check_pose_deg(ankle_deg, subtalar_deg)
            self.q = q
            data = s.at_pose(q)
            tensions = {n: v["tension_N"] for kind in ("ligaments", "muscles") for n, v in data[kind].items()}
            self._pose_scene(q, tensions)
            self.pose_text.content = (f"pose: theta_a = {ankle_deg:.2f} deg, theta_s = {subtalar_deg:.2f} deg, "
                                      f"knee {s.knee_deg_used:g} deg")
            self.panel.content = panel_markdown(data)
            return data

    def _knee_changed(self) -> None:
        with self.lock:
            s = self.session
            s.knee_deg = float(self.knee.value)
            s._set_attachments(s.attachments)
            s.knee_deg_used = float(s.model.param("knee_deg"))
            self.set_pose(self.ankle.value, self.subtalar.value)
            self._refresh_element()

    # ---- attachment editing ---------------------------------------------------------------------------
    def select(self, name: str) -> None:
        """Show element ``name``: its point handles (children of their body frames) and its curves."""
        with self.lock:
            self.selected = name
            self.drag_points = None
            for h in getattr(self, "handles", []):
                h.remove()
            self.handles = []
            pts = self.session.points_G0(name)
            pth = self.session.path(name)
            for i, (body, p) in enumerate(zip(pth.bodies, pts)):
                h = self.server.scene.add_transform_controls(
                    f"/{body}/handle_{i}", scale=0.03, disable_rotations=True, position=tuple(p), depth_test=False)
                h.on_update(lambda event, i=i: self._handle_event(i, event))
                self.handles.append(h)
            self._refresh_element()

    def _refresh_element(self) -> None:
        s, name = self.session, self.selected
        c = s.curves(name)
        self._show_curves(c)
        self._show_checks(name)
        e = s.attachments.element(name)
        self.edit_status.content = (f"**{name}** ({e.kind}): {len(e.points)} points; drag a handle, it snaps to "
                                    f"the bone surface. Neutral length {1e3 * s.attachments.neutral_length(e, s.anatomy):.2f} mm"
                                    + (f", rest length {1e3 * c.rest_length_m:.2f} mm" if c.rest_length_m else ""))
        self.undo_button.disabled = not s.undo_stack

    def _show_curves(self, c) -> None:
        """The chosen sweep's curves of the element: as edited (red) and as loaded (grey, dashed)."""
        sweep = self.sweep.value
        x = np.rad2deg(c.ankle_rad if sweep == "ankle" else c.subtalar_rad)
        if self._loaded_curves is None or self._loaded_curves[0] != self.selected:
            self._loaded_curves = (self.selected, c)
        ref = self._loaded_curves[1]
        passive = c.passive_moment_Nm or self.session.passive_curves()
        ref_passive = ref.passive_moment_Nm or passive
        for key, scale, data, base in (("L", 1e3, c.length_m, ref.length_m), ("R", 1e3, c.moment_arm_m, ref.moment_arm_m),
                                       ("F", 1.0, c.force_N, ref.force_N), ("P", 1.0, passive, ref_passive)):
            self.plots[key].data = (x, scale * np.asarray(data[sweep]), scale * np.asarray(base[sweep]))

    def _show_checks(self, name: str) -> None:
        from anklerehab.studio.checks import element_checks

        rows = element_checks(self.session, name)
        lines = ["| check | model | reference | |", "|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['name']} | {r['model']} | {r['reference']} | {'PASS' if r['ok'] else 'FAIL'} |")
        self.checks.content = "**checks of this element**\n\n" + "\n".join(lines)

    def _handle_event(self, index: int, event) -> None:
        """A handle's drag: start, moves, release (callbacks may arrive out of order: a move after the
        release is dropped)."""
        p = np.asarray(event.target.position, float)
        if event.phase == "start":
            self._dragging = True
        elif event.phase == "update":
            if self._dragging:
                self.drag(index, p)
        else:
            self._dragging = False
            self.release(index, p)

    def drag(self, index: int, p_G0: np.ndarray) -> float:
        """A handle moved: snap, recompute the element's curves, redraw. Returns the seconds taken."""
        t0 = time.perf_counter()
        with self.lock:
            s, name = self.session, self.selected
            snap = s.snap(name, index, p_G0)
            pts = s.points_G0(name) if self.drag_points is None else self.drag_points.copy()
            pts[index] = snap["snapped_G0"]
            self.drag_points = pts
            c = s.curves(name, pts)
            self._show_curves(c)
            tensions = {n: 0.0 for n in ()}
            data = s.at_pose(self.q)
            tensions = {n: v["tension_N"] for kind in ("ligaments", "muscles") for n, v in data[kind].items()}
            self._pose_scene(self.q, tensions)
            state = snap["problem"] or "allowed"
            self.edit_status.content = (f"**{name}** point {index} on the {snap['bone']}: "
                                        f"{1e3 * snap['distance_m']:.2f} mm from the surface (snapped); {state}; "
                                        f"curves in {1e3 * c.seconds:.1f} ms")
        dt = time.perf_counter() - t0
        self.latencies_s.append(dt)
        return dt

    def release(self, index: int, p_G0: np.ndarray) -> None:
        """The drag ended: commit the snapped point (model rebuilt) or put the handle back."""
        with self.lock:
            s, name = self.session, self.selected
            try:
                edit = s.commit(name, index, p_G0)
                msg = f"moved {name} point {index}; model rebuilt"
            except AnkleRehabError as exc:
                edit, msg = None, f"**refused**: {exc}"
            self.drag_points = None
            pts = s.points_G0(name)
            for h, p in zip(self.handles, pts):
                h.position = tuple(p)
            self.set_pose(*np.rad2deg(self.q))
            self._refresh_element()
            self.save_status.content = msg + (" (unsaved)" if s.dirty else "")
            return edit

    def undo(self):
        with self.lock:
            edit = self.session.undo()
            if edit is None:
                return None
            self.select(self.selected)
            self.set_pose(*np.rad2deg(self.q))
            self.save_status.content = f"undone: {edit.element} point {edit.index}"
            return edit

    def _save_clicked(self) -> None:
        try:
            path = self.save(self.save_path.value.strip() or None)
            self.save_status.content = f"saved {path}"
        except (AnkleRehabError, OSError) as exc:
            self.save_status.content = f"**not saved**: {exc}"

    def save(self, path) -> Path:
        with self.lock:
            from anklecore.io import check_output_file

            if path is not None:
                check_output_file(path, "studio attachment file")
            return self.session.save(path)

    # ---- plan view -----------------------------------------------------------------------------------------
    def _load_plan_clicked(self) -> None:
        try:
            self.load_plan(self.plan_path.value.strip())
        except (AnkleRehabError, OSError) as exc:
            self.plan_status.content = f"**not loaded**: {exc}"

    def _load_execution_clicked(self) -> None:
        try:
            self.load_execution(self.exec_path.value.strip())
        except (AnkleRehabError, OSError) as exc:
            self.plan_status.content = f"**not loaded**: {exc}"

    def load_plan(self, path) -> None:
        from anklerehab.studio.plan_view import PlanReplay

        with self.lock:
            self.plan = PlanReplay.from_plan(path, self.session.model)
            self.plan_time.max = float(self.plan.t[-1])
            self.plan_time.step = float(max(self.plan.t[-1] / 400.0, 1e-3))
            self.plan_time.disabled = False
            self.plan_status.content = self.plan.describe()
            self.plan_loads.data = self.plan.load_series()
            self.plan_loads.series = self.plan.load_series_labels()
            self._plan_time_changed()

    def load_execution(self, folder) -> None:
        with self.lock:
            if self.plan is None:
                raise AnkleRehabError("studio: load the plan first (--plan), then its execution folder")
            self.plan = self.plan.with_execution(folder)
            self.plan_status.content = self.plan.describe()
            self.plan_loads.data = self.plan.load_series()
            self.plan_loads.series = self.plan.load_series_labels()
            self._plan_time_changed()

    def _plan_time_changed(self) -> None:
        if self.plan is None:
            return
        with self.lock:
            t = float(self.plan_time.value)
            q = self.plan.q_at(t)
            try:
                self.set_pose(*np.rad2deg(q))
            except AnkleRehabError as exc:
                self.plan_status.content = f"**{exc}**"
                return
            self.plan_image.image = self.plan.path_image(t)

    def _play_loop(self) -> None:
        while True:
            time.sleep(0.1)
            if self.server is None or self.plan is None or not self.plan_play.value:
                continue
            t = self.plan_time.value + 0.1
            self.plan_time.value = 0.0 if t > self.plan.t[-1] else t


def panel_markdown(data: dict) -> str:
    """Every element's length, moment arms and tension at the pose (a markdown table, mm and N)."""
    lines = ["| element | L (mm) | r_a (mm) | r_s (mm) | tension (N) |", "|---|---|---|---|---|"]
    for kind in ("ligaments", "muscles"):
        for name, v in data[kind].items():
            r = v["moment_arm_m"]
            lines.append(f"| {name} | {1e3 * v['length_m']:.3f} | {1e3 * r[0]:.3f} | {1e3 * r[1]:.3f} | "
                         f"{v['tension_N']:.2f} |")
    return "\n".join(lines)
