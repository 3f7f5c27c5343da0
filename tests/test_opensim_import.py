"""``anklerehab model import`` (biomech.opensim_import): a subject's OpenSim model as a model file.

Two sources: a gait2392-like model built here with the opensim API (femur - knee - tibia - ankle -
talus - subtalar - calcaneus - mtp - toes, gait2392 muscle names, gastrocnemius origins on the femur,
the knee flexed by its default value, one mesh as ASCII .vtp in a Geometry folder, one scaled, one
on an offset frame), and the package's own export (round trip). Expected values come from OpenSim
itself (its muscle lengths and moment arms at the poses) and from the default model (the ligaments,
placed by the same landmark rules on the same bones). OpenSim runs in child processes."""
import json
import subprocess
import sys

import numpy as np
import pytest

from anklecore.errors import DataFileError
from biomech import opensim_export as E
from biomech import opensim_import as I
from biomech.model import build_default_model, build_model_from_file
from cli_run import run_cli

pytestmark = pytest.mark.skipif(not E.opensim_available(),
                                reason="opensim is not importable (optional: pip install opensim)")

POSES_DEG = [(0, 0), (20, 0), (-25, 0), (0, 15), (0, -15), (20, 10), (-20, -10), (30, -15)]
KNEE_FLEXION_DEG = 60.0
# our muscle -> the gait2392 name the test model gives it (and one muscle of no counterpart)
G2392_NAMES = {"GAS_MED": "med_gas_r", "SOL": "soleus_r", "TIBANT": "tib_ant_r", "PERLONG": "per_long_r",
               "TIBPOST": "tib_post_r"}
FEMUR_POINT = np.array([-0.02, -0.39, -0.02])  # med_gas origin in the femur frame (x ant, y sup, z lat)
BODY_OF_BONE = {"tibia": "tibia_r", "fibula": "tibia_r", "talus": "talus_r", "foot": "calcn_r", "toes": "toes_r"}

BUILDER = r'''
import json, sys
import opensim as osim
spec = json.load(open(sys.argv[1]))
V = lambda v: osim.Vec3(*[float(x) for x in v])
m = osim.Model()
m.setName("gait2392_like")
bodies = {"ground": m.getGround()}
for b in spec["bodies"]:
    body = osim.Body(b["name"], b["mass"], V(b["com"]), osim.Inertia(*b["inertia"]))
    m.addBody(body)
    bodies[b["name"]] = body
for j in spec["joints"]:
    P, C = bodies[j["parent"]], bodies[j["child"]]
    if j["type"] == "weld":
        joint = osim.WeldJoint(j["name"], P, V(j["loc_p"]), V(j["ori_p"]), C, V(j["loc_c"]), V(j["ori_c"]))
    else:
        st = osim.SpatialTransform()
        for k in range(6):
            ta = st.updTransformAxis(k)
            if k < 3:
                ta.setAxis(V(j["axes"][k]))
            if k == 0:
                names = osim.ArrayStr(); names.append(j["coordinate"]); ta.setCoordinateNames(names)
                ta.set_function(osim.LinearFunction(1.0, 0.0))
            else:
                ta.set_function(osim.Constant(0.0))
        joint = osim.CustomJoint(j["name"], P, V(j["loc_p"]), V(j["ori_p"]), C, V(j["loc_c"]), V(j["ori_c"]), st)
    m.addJoint(joint)
m.finalizeFromProperties()
for j in spec["joints"]:
    if j["type"] != "weld":
        c = m.updCoordinateSet().get(j["coordinate"])
        c.setRangeMin(j["range"][0]); c.setRangeMax(j["range"][1]); c.setDefaultValue(j["default"])
for g in spec["meshes"]:
    mesh = osim.Mesh(g["file"])
    mesh.set_scale_factors(V(g["scale"]))
    if g.get("offset"):
        a, b, c = g["offset"]["ori"]
        rot = osim.Rotation(osim.BodyRotationSequence, a, osim.CoordinateAxis(0), b, osim.CoordinateAxis(1),
                            c, osim.CoordinateAxis(2))
        frame = osim.PhysicalOffsetFrame(g["body"] + "_offset", bodies[g["body"]], osim.Transform(rot, V(g["offset"]["loc"])))
        bodies[g["body"]].addComponent(frame)
        frame.attachGeometry(mesh)
    else:
        bodies[g["body"]].attachGeometry(mesh)
for mu in spec["muscles"]:
    x = osim.Millard2012EquilibriumMuscle(mu["name"], mu["F"], mu["lopt"], mu["lts"], mu["pen"])
    x.set_ignore_tendon_compliance(True); x.set_ignore_activation_dynamics(True)
    for k, (body, p) in enumerate(mu["points"]):
        x.addNewPathPoint(f"{mu['name']}-P{k + 1}", bodies[body], V(p))
    m.addForce(x)
m.finalizeConnections()
m.initSystem()
m.printToXML(sys.argv[2])
'''


def _write_vtp(path, vertices, faces):
    pts = " ".join(f"{v:.17g}" for v in np.asarray(vertices).ravel())
    conn = " ".join(str(i) for i in np.asarray(faces).ravel())
    offs = " ".join(str(3 * (k + 1)) for k in range(len(faces)))
    path.write_text(
        '<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1">\n<PolyData>\n'
        f'<Piece NumberOfPoints="{len(vertices)}" NumberOfPolys="{len(faces)}">\n'
        f'<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">{pts}</DataArray></Points>\n'
        f'<Polys><DataArray type="Int32" Name="connectivity" format="ascii">{conn}</DataArray>\n'
        f'<DataArray type="Int32" Name="offsets" format="ascii">{offs}</DataArray></Polys>\n'
        '</Piece>\n</PolyData>\n</VTKFile>\n', encoding="utf-8")


def _rotation_xyz(a, b, c):
    """Body-fixed X-Y-Z rotation matrix (OpenSim's BodyRotationSequence about x, y, z)."""
    def R(axis, t):
        ct, st = np.cos(t), np.sin(t)
        return {0: np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]]),
                1: np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]]),
                2: np.array([[ct, -st, 0], [st, ct, 0], [0, 0, 1]])}[axis]
    return R(0, a) @ R(1, b) @ R(2, c)


def build_gait2392_like(folder):
    """The test subject: the default anatomy's bones in myo-sim's (= gait2392's) body frames."""
    from geometry.anatomy import load_default_anatomy
    from geometry.attachments import load_attachments

    a = load_default_anatomy("right")
    T = {b: a.T_G_bone(b) for b in ("tibia", "talus", "foot", "toes")}
    Tinv = {b: np.linalg.inv(t) for b, t in T.items()}
    (folder / "Geometry").mkdir(parents=True)
    meshes = []
    for bone in ("tibia", "fibula", "talus", "foot", "toes"):
        body = BODY_OF_BONE[bone]
        v, f = np.asarray(a.bones[bone].vertices), np.asarray(a.bones[bone].faces).astype(np.int64)
        entry = {"body": body, "scale": [1.0, 1.0, 1.0]}
        if bone == "talus":  # an ASCII .vtp in the Geometry folder, as OpenSim's own models have
            _write_vtp(folder / "Geometry" / "r_talus.vtp", v, f)
            entry["file"] = "r_talus.vtp"
        else:
            if bone == "tibia":  # stored at half size, scaled by 2 in the model
                v, entry["scale"] = v / 2.0, [2.0, 2.0, 2.0]
            if bone == "fibula":  # on an offset frame of the tibia body
                ori, loc = [0.1, -0.2, 0.3], np.array([0.01, -0.02, 0.005])
                entry["offset"] = {"ori": ori, "loc": loc.tolist()}
                v = (v - loc) @ _rotation_xyz(*ori)  # file coordinates = the offset frame's
            import trimesh
            name = {"tibia": "r_tibia.stl", "fibula": "r_fibula.stl", "foot": "r_foot.stl", "toes": "r_bofoot.stl"}[bone]
            trimesh.Trimesh(v, f, process=False).export(folder / name)
            entry["file"] = name
        meshes.append(entry)

    def in_body(bone, p_G):
        t = Tinv["foot" if bone == "foot" else bone]
        return (t[:3, :3] @ p_G + t[:3, 3]).tolist()

    # knee: rotation about the tibia's z (lateral) at the tibia origin; the femur frame 0.4 m above,
    # flexion = negative coordinate (gait2392's sign)
    ankle_G, sub_G = a.joint("ankle").position_G, a.joint("subtalar").position_G
    R_tib = T["tibia"][:3, :3]

    def axis_in(bone, u_G):
        return (T[bone][:3, :3].T @ u_G).tolist()

    def rel_ori(parent, child):  # child offset orientation so both offset frames coincide at q = 0
        R = T[child][:3, :3].T @ T[parent][:3, :3]
        # body-fixed XYZ angles of R (small here: the myo-sim frames are nearly aligned)
        b = np.arcsin(np.clip(R[0, 2], -1, 1))
        return [float(np.arctan2(-R[1, 2], R[2, 2])), float(b), float(np.arctan2(-R[0, 1], R[0, 0]))]

    def complete(u):
        u = np.asarray(u, float)
        h = np.array([1.0, 0, 0]) if abs(u[0]) < 0.9 else np.array([0, 1.0, 0])
        b = np.cross(u, h)
        b /= np.linalg.norm(b)
        return [u.tolist(), b.tolist(), np.cross(u, b).tolist()]

    # ankle_angle = -theta_a (about minus our axis), subtalar_angle = theta_s
    ank_ax = axis_in("tibia", -np.asarray(a.joint("ankle").axis_G))
    sub_ax = axis_in("talus", np.asarray(a.joint("subtalar").axis_G))
    joints = [
        {"type": "weld", "name": "ground_femur", "parent": "ground", "child": "femur_r", "loc_p": [0, 0.9, 0],
         "ori_p": [0, 0, 0], "loc_c": [0, 0, 0], "ori_c": [0, 0, 0]},
        {"type": "custom", "name": "knee_r", "parent": "femur_r", "child": "tibia_r", "loc_p": [0, -0.4, 0],
         "ori_p": [0, 0, 0], "loc_c": [0, 0, 0], "ori_c": [0, 0, 0], "axes": complete([0, 0, 1]),
         "coordinate": "knee_angle_r", "range": [-2.0944, 0.1745], "default": -np.deg2rad(KNEE_FLEXION_DEG)},
        {"type": "custom", "name": "ankle_r", "parent": "tibia_r", "child": "talus_r", "loc_p": in_body("tibia", ankle_G),
         "ori_p": [0, 0, 0], "loc_c": in_body("talus", ankle_G), "ori_c": rel_ori("tibia", "talus"),
         "axes": complete(ank_ax), "coordinate": "ankle_angle_r", "range": [-1.0, 1.0], "default": 0.0},
        {"type": "custom", "name": "subtalar_r", "parent": "talus_r", "child": "calcn_r", "loc_p": in_body("talus", sub_G),
         "ori_p": [0, 0, 0], "loc_c": in_body("foot", sub_G), "ori_c": rel_ori("talus", "foot"),
         "axes": complete(sub_ax), "coordinate": "subtalar_angle_r", "range": [-1.0, 1.0], "default": 0.0},
        {"type": "custom", "name": "mtp_r", "parent": "calcn_r", "child": "toes_r", "loc_p": in_body("foot", T["toes"][:3, 3]),
         "ori_p": [0, 0, 0], "loc_c": [0, 0, 0], "ori_c": rel_ori("foot", "toes"), "axes": complete([0, 0, 1]),
         "coordinate": "mtp_angle_r", "range": [-1.0, 1.0], "default": 0.0},
    ]
    bodies = [{"name": "femur_r", "mass": 9.0, "com": [0, -0.17, 0], "inertia": [0.1, 0.03, 0.1, 0, 0, 0]},
              {"name": "tibia_r", "mass": 3.5, "com": [0, -0.19, 0], "inertia": [0.05, 0.005, 0.05, 0, 0, 0]},
              {"name": "talus_r", "mass": 0.1, "com": [0, 0, 0], "inertia": [0.001, 0.001, 0.001, 0, 0, 0]},
              {"name": "calcn_r", "mass": 1.25, "com": [0.1, 0.03, 0], "inertia": [0.0014, 0.0039, 0.0041, 0, 0, 0]},
              {"name": "toes_r", "mass": 0.2, "com": [0.035, 0.006, -0.018], "inertia": [0.0001, 0.0002, 0.0001, 0, 0, 0]}]
    att = load_attachments()
    muscles = []
    for ours, g_name in G2392_NAMES.items():
        e = att.element(ours)
        pts = []
        for pt, p_G in zip(e.points, att.points_G(e, a)):
            pts.append([BODY_OF_BONE[pt.bone], in_body("tibia" if pt.bone == "fibula" else pt.bone, p_G)])
        if ours == "GAS_MED":
            pts[0] = ["femur_r", FEMUR_POINT.tolist()]
        muscles.append({"name": g_name, "F": e.param("F_max_N").value, "lopt": e.param("optimal_fiber_length_m").value,
                        "lts": e.param("tendon_slack_length_m").value, "pen": e.param("pennation_rad").value,
                        "points": pts})
    # a muscle the model does not have (flexor hallucis longus): not imported
    muscles.append({"name": "flex_hal_r", "F": 322.0, "lopt": 0.043, "lts": 0.38, "pen": 0.17,
                    "points": [["tibia_r", in_body("tibia", att.points_G(att.element("FLEXDIG"), a)[0])],
                               ["calcn_r", in_body("foot", att.points_G(att.element("FLEXDIG"), a)[-1])]]})
    spec = {"bodies": bodies, "joints": joints, "meshes": meshes, "muscles": muscles}
    (folder / "spec.json").write_text(json.dumps(spec), encoding="utf-8")
    (folder / "build.py").write_text(BUILDER, encoding="utf-8")
    out = folder / "subject.osim"
    res = subprocess.run([sys.executable, str(folder / "build.py"), str(folder / "spec.json"), str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return out


@pytest.fixture(scope="module")
def g2392(tmp_path_factory):
    folder = tmp_path_factory.mktemp("g2392")
    osim_path = build_gait2392_like(folder)
    info = I.import_osim(osim_path, folder / "out" / "subject.yaml", knee_deg=KNEE_FLEXION_DEG)
    return osim_path, info, build_model_from_file(info["model_file"], knee_angle_deg=None)


def test_gait2392_like_subject_muscles_equal_opensims(g2392):
    osim_path, info, model = g2392
    assert set(info["muscles"]) == set(G2392_NAMES)  # flex_hal_r has no counterpart: not imported
    assert "GAS_LAT" in info["muscles_left_out"] and "EXTDIG" in info["muscles_left_out"]
    assert model.param("knee_deg") == KNEE_FLEXION_DEG
    q = np.deg2rad(POSES_DEG)
    rows = E.evaluate_osim(osim_path, "right", q, [G2392_NAMES[n] for n in model.muscle_names], [])
    for qk, row in zip(q, rows):
        L_mus = np.asarray(model.f_lengths(qk, model.p_nominal)[1]).ravel()
        R_mus = np.asarray(model.f_moment_arms(qk, model.p_nominal)[1])
        # the gastrocnemius origin sits on the femur, the knee flexed by its default value in OpenSim
        np.testing.assert_allclose(L_mus, row["muscle_length"], atol=1e-9)
        np.testing.assert_allclose(R_mus * np.array([-1.0, 1.0]), row["muscle_moment_arm"], atol=1e-8)
    F_max = model.param("muscles.SOL.F_max_N")
    assert F_max == pytest.approx(build_default_model().param("muscles.SOL.F_max_N"))


def test_gait2392_like_subject_ligaments_as_the_default_placement(g2392):
    """Same bones in the same place: the landmark rules place every ligament where they place it on
    the default anatomy, so the ligament lengths and rest lengths are the default model's."""
    _, _, model = g2392
    default = build_default_model()
    assert model.ligament_names == default.ligament_names
    for q in np.deg2rad(POSES_DEG):
        L = np.asarray(model.f_lengths(q, model.p_nominal)[0]).ravel()
        L0 = np.asarray(default.f_lengths(q, default.p_nominal)[0]).ravel()
        np.testing.assert_allclose(L, L0, atol=5e-6)
    for name in default.ligament_names:
        assert model.param(f"ligaments.{name}.rest_length_m") == pytest.approx(
            default.param(f"ligaments.{name}.rest_length_m"), abs=5e-6)
    np.testing.assert_allclose(model.axes.axis_subtalar_G, default.axes.axis_subtalar_G, atol=1e-9)
    # the foot is calcn + toes (1.45 kg), the talus mass is stated as not modelled
    assert model.foot_mass == pytest.approx(1.45)


def test_round_trip_export_import_gives_the_same_model(tmp_path):
    model = build_default_model()
    osim_path = tmp_path / "exp" / "ankle.osim"
    E.export_osim(model, osim_path)
    info = I.import_osim(osim_path, tmp_path / "subject.yaml")
    back = build_model_from_file(info["model_file"])
    assert back.muscle_names == model.muscle_names and back.ligament_names == model.ligament_names
    for q in np.deg2rad(POSES_DEG):
        for k in range(2):  # ligaments, muscles
            np.testing.assert_allclose(np.asarray(back.f_lengths(q, back.p_nominal)[k]),
                                       np.asarray(model.f_lengths(q, model.p_nominal)[k]), atol=5e-6 if k == 0 else 1e-9)
            np.testing.assert_allclose(np.asarray(back.f_moment_arms(q, back.p_nominal)[k]),
                                       np.asarray(model.f_moment_arms(q, model.p_nominal)[k]), atol=5e-6 if k == 0 else 1e-9)
    np.testing.assert_allclose(back.p_nominal, model.p_nominal, atol=5e-6)
    assert back.foot_mass == pytest.approx(model.foot_mass)
    np.testing.assert_allclose(back.foot_inertia_G0, model.foot_inertia_G0, atol=1e-12)


def test_cli_import_and_model_option_take_an_osim(tmp_path, capsys, g2392):
    osim_path = g2392[0]
    code, out, err = run_cli(capsys, "model", "import", osim_path, "--out", tmp_path / "s.yaml",
                             "--knee", KNEE_FLEXION_DEG, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["muscles_left_out"] and (tmp_path / "s_meshes" / "talus.stl").is_file()
    code, out, err = run_cli(capsys, "lengths", "--ankle", 10, "--subtalar", 5, "--model", tmp_path / "s.yaml",
                             "--json")
    assert code == 0, err
    # a knee other than the import's is refused (the femur points were mapped at that angle)
    code, _, err = run_cli(capsys, "lengths", "--ankle", 10, "--subtalar", 5, "--model", tmp_path / "s.yaml",
                           "--knee", 30)
    assert code == 2 and "imported at knee 60" in err


def test_missing_bodies_and_meshes_are_named(tmp_path, g2392):
    osim_path = g2392[0]
    with pytest.raises(DataFileError, match="no body tibia_l, talus_l, calcn_l"):
        I.import_osim(osim_path, tmp_path / "a.yaml", side="left")
    moved = tmp_path / "moved" / "subject.osim"
    moved.parent.mkdir()
    moved.write_text(osim_path.read_text())
    with pytest.raises(DataFileError, match=r"mesh file 'r_\w+.stl' of body tibia_r not found \(looked in"):
        I.import_osim(moved, tmp_path / "b.yaml", knee_deg=KNEE_FLEXION_DEG)
    assert not (tmp_path / "a.yaml").exists() and not (tmp_path / "b.yaml").exists()
