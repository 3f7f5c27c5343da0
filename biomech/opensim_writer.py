"""OpenSim side of the model export (biomech.opensim_export), run as a child process.

OpenSim's PyPI wheel bundles its own CasADi build, and the two cannot be loaded into one Python
process (each fails with undefined casadi symbols). So this file imports nothing of ours and no
casadi: ``biomech.opensim_export`` computes every number with the model's casadi Functions, writes
them as a JSON spec, and runs this script, which only calls the opensim API.

    python opensim_writer.py build SPEC.json OUT.osim      build and print the model
    python opensim_writer.py evaluate REQUEST.json          lengths, moment arms, forces at poses
    python opensim_writer.py inspect REQUEST.json           a subject model's bodies, joints, meshes, muscles
Both print one JSON object on stdout; errors go to stderr with exit code 2 (1: opensim missing).
Importing this file does not import opensim (``main`` does).
"""
from __future__ import annotations

import json
import sys

osim = None  # the opensim module, imported by main() (importing this file stays harmless, e.g. for the docs)


def _vec3(v):
    return osim.Vec3(float(v[0]), float(v[1]), float(v[2]))


def _independent_axes(axis):
    """Two unit vectors completing ``axis`` to an orthonormal basis (CustomJoint needs three
    independent rotation axes; the two extra ones are held at 0)."""
    a = [float(x) for x in axis]
    helper = [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]
    b = [a[1] * helper[2] - a[2] * helper[1], a[2] * helper[0] - a[0] * helper[2], a[0] * helper[1] - a[1] * helper[0]]
    n = sum(x * x for x in b) ** 0.5
    b = [x / n for x in b]
    c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    return b, c


def build(spec: dict, out: str) -> dict:
    model = osim.Model()
    model.setName(spec["name"])
    model.set_credits(spec.get("credits", ""))
    model.setGravity(_vec3(spec["gravity"]))
    bodies = {"ground": model.getGround()}
    for b in spec["bodies"]:
        xx, yy, zz, xy, xz, yz = b["inertia"]
        body = osim.Body(b["name"], float(b["mass"]), _vec3(b["com"]), osim.Inertia(xx, yy, zz, xy, xz, yz))
        for mesh in b["meshes"]:
            body.attachGeometry(osim.Mesh(mesh))
        model.addBody(body)
        bodies[b["name"]] = body
    for j in spec["joints"]:
        parent, child = bodies[j["parent"]], bodies[j["child"]]
        if j["type"] == "weld":
            joint = osim.WeldJoint(j["name"], parent, child)
        else:
            st = osim.SpatialTransform()
            axis = j["axis"]
            extra = _independent_axes(axis)
            for k, ax in enumerate([axis, *extra]):
                ta = st.updTransformAxis(k)
                ta.setAxis(_vec3(ax))
                if k == 0:
                    names = osim.ArrayStr()
                    names.append(j["coordinate"])
                    ta.setCoordinateNames(names)
                    ta.set_function(osim.LinearFunction(1.0, 0.0))
                else:
                    ta.set_function(osim.Constant(0.0))
            for k in range(3, 6):
                st.updTransformAxis(k).set_function(osim.Constant(0.0))
            loc = _vec3(j["location"])
            joint = osim.CustomJoint(j["name"], parent, loc, osim.Vec3(0), child, loc, osim.Vec3(0), st)
        model.addJoint(joint)
    model.finalizeFromProperties()  # creates the CustomJoints' coordinates
    for j in spec["joints"]:
        if j["type"] == "custom":
            coord = model.updCoordinateSet().get(j["coordinate"])
            coord.setRangeMin(float(j["range"][0]))
            coord.setRangeMax(float(j["range"][1]))
            coord.setDefaultValue(0.0)
            coord.setDefaultClamped(False)
    for m in spec["muscles"]:
        mus = osim.Millard2012EquilibriumMuscle(m["name"], m["F_max"], m["l_opt"], m["l_ts"], m["pennation"])
        mus.set_max_contraction_velocity(m["v_max"])
        mus.set_ignore_tendon_compliance(bool(m["rigid_tendon"]))
        mus.set_ignore_activation_dynamics(True)
        mus.set_minimum_activation(m["minimum_activation"])
        mus.set_default_activation(m["minimum_activation"])
        mus.set_fiber_damping(m["fiber_damping"])
        mus.upd_TendonForceLengthCurve().set_strain_at_one_norm_force(m["tendon_strain_at_one_norm_force"])
        mus.upd_FiberForceLengthCurve().set_strain_at_one_norm_force(m["fiber_strain_at_one_norm_force"])
        for k, (body, p) in enumerate(m["points"]):
            mus.addNewPathPoint(f"{m['name']}-P{k + 1}", bodies[body], _vec3(p))
        model.addForce(mus)
    for lig in spec["ligaments"]:
        force = osim.ExpressionBasedPointToPointForce(lig["body1"], _vec3(lig["point1"]),
                                                       lig["body2"], _vec3(lig["point2"]), lig["expression"])
        force.setName(lig["name"])
        model.addForce(force)
    model.finalizeConnections()
    model.initSystem()
    model.printToXML(out)
    return {"written": out, "opensim_version": osim.GetVersion()}


def evaluate(request: dict) -> dict:
    """At each pose (OpenSim coordinate values): muscle lengths and moment arms, ligament lengths
    and force magnitudes, and the generalised forces of (a) ligaments and gravity, (b) all forces
    with the muscles at rest, from inverse dynamics at zero speed and acceleration."""
    model = osim.Model(request["path"])
    coords = request["coordinates"]
    state = model.initSystem()
    cs = model.getCoordinateSet()
    fs = model.getForceSet()
    muscles = [osim.Muscle.safeDownCast(fs.get(n)) for n in request["muscles"]]
    ligaments = [osim.ExpressionBasedPointToPointForce.safeDownCast(fs.get(n)) for n in request["ligaments"]]
    bodyset = model.getBodySet()

    def frame(name):
        return model.getGround() if name == "ground" else bodyset.get(name)

    id_solver = osim.InverseDynamicsSolver(model)
    out = {"opensim_version": osim.GetVersion(), "poses": []}
    for pose in request["poses"]:
        for name, value in zip(coords, pose):
            cs.get(name).setValue(state, float(value), False)
        model.assemble(state)
        for name in coords:
            cs.get(name).setSpeedValue(state, 0.0)
        model.realizeVelocity(state)
        row = {"muscle_length": [mu.getLength(state) for mu in muscles],
               "muscle_moment_arm": [[mu.computeMomentArm(state, cs.get(c)) for c in coords] for mu in muscles],
               "ligament_length": [], "ligament_force": []}
        for lig in ligaments:
            p1 = frame(lig.getBody1Name()).findStationLocationInGround(state, lig.getPoint1())
            p2 = frame(lig.getBody2Name()).findStationLocationInGround(state, lig.getPoint2())
            row["ligament_length"].append(sum((p1.get(k) - p2.get(k)) ** 2 for k in range(3)) ** 0.5)
        model.realizeDynamics(state)
        row["ligament_force"] = [lig.getForceMagnitude(state) for lig in ligaments]
        udot = osim.Vector(state.getNU(), 0.0)
        for key, muscles_on in (("Q_ligaments_gravity", False), ("Q_relaxed", True)):
            for mu in muscles:
                mu.setAppliesForce(state, muscles_on)
            model.realizeDynamics(state)
            tau = id_solver.solve(state, udot)
            # inverse dynamics gives what must be applied to hold the pose: -(the forces' generalised force)
            row[key] = [-tau.get(_u_index(model, cs.get(c))) for c in coords]
        for mu in muscles:
            mu.setAppliesForce(state, True)
        out["poses"].append(row)
    return out


def _u_index(model, coord):
    """Index of the coordinate's speed in the system's u vector (one per mobility here)."""
    names = [model.getCoordinateSet().get(i).getName() for i in range(model.getCoordinateSet().getSize())]
    return names.index(coord.getName())


def _mat(R):
    return [[R.get(i, j) for j in range(3)] for i in range(3)]


def _transform(T):
    """SimTK Transform -> 4x4 nested list."""
    R, p = _mat(T.R()), T.p()
    return [R[0] + [p.get(0)], R[1] + [p.get(1)], R[2] + [p.get(2)], [0.0, 0.0, 0.0, 1.0]]


def _joint_of_child(model, body_name):
    js = model.getJointSet()
    for i in range(js.getSize()):
        j = js.get(i)
        if j.getChildFrame().findBaseFrame().getName() == body_name:
            return j
    return None


def inspect(request: dict) -> dict:
    """A subject model as plain data, at the import pose (ankle, subtalar and toe joints at 0, the knee
    flexed by ``knee_rad``): per needed body its meshes (file, scale, pose in the body), inertial and
    pose in the tibia frame; the ankle and subtalar joints (coordinate, child frame origin and rotation
    axis in the tibia frame, from the motion at +``delta`` rad); the muscles (parameters, path points
    in their bodies). Errors name what is missing (ValueError -> exit 2)."""
    model = osim.Model(request["path"])
    state = model.initSystem()
    s = request["side_suffix"]
    where = request["path"]
    bodyset = model.getBodySet()
    have = [bodyset.get(i).getName() for i in range(bodyset.getSize())]
    need = {k: f"{k}_{s}" for k in ("tibia", "talus", "calcn")}
    missing = [n for n in need.values() if n not in have]
    if missing:
        raise ValueError(f"{where}: no body {', '.join(missing)} (bodies: {', '.join(have)}); the import needs "
                         f"tibia_{s}, talus_{s} and calcn_{s} (gait2392 / Rajagopal names)")
    tibia = bodyset.get(need["tibia"])
    joints = {}
    for key, child in (("ankle", need["talus"]), ("subtalar", need["calcn"])):
        j = _joint_of_child(model, child)
        if j is None or j.numCoordinates() < 1:
            raise ValueError(f"{where}: no joint with a coordinate moves body {child} (the {key} joint)")
        free = [j.get_coordinates(k) for k in range(j.numCoordinates())]
        if len(free) != 1:
            raise ValueError(f"{where}: joint {j.getName()} ({key}) has {len(free)} coordinates "
                             f"({', '.join(c.getName() for c in free)}); the import needs one revolute coordinate")
        joints[key] = (j, free[0])
    parent_of_talus = joints["ankle"][0].getParentFrame().findBaseFrame().getName()
    if parent_of_talus != need["tibia"]:
        raise ValueError(f"{where}: the ankle joint {joints['ankle'][0].getName()} connects {parent_of_talus} to "
                         f"{need['talus']}, not {need['tibia']}")
    cs = model.getCoordinateSet()
    for i in range(cs.getSize()):
        c = cs.get(i)
        if c.getLocked(state):
            c.setLocked(state, False)
    # the import pose: every coordinate at its default, the ankle, subtalar and toes at 0
    toes_name = f"toes_{s}" if f"toes_{s}" in have else None
    zero = [joints["ankle"][1], joints["subtalar"][1]]
    if toes_name:
        mtp = _joint_of_child(model, toes_name)
        if mtp is not None:
            zero += [mtp.get_coordinates(k) for k in range(mtp.numCoordinates())]
    for c in zero:
        c.setValue(state, 0.0, False)
    knee_info = None
    knee_joint = _joint_of_child(model, need["tibia"])
    femur_name = knee_joint.getParentFrame().findBaseFrame().getName() if knee_joint is not None else "ground"
    knee_coord = None
    if knee_joint is not None:
        for k in range(knee_joint.numCoordinates()):
            if knee_joint.get_coordinates(k).getName().startswith("knee_angle"):
                knee_coord = knee_joint.get_coordinates(k)
    model.assemble(state)

    def ankle_x_in_femur(value):
        knee_coord.setValue(state, value, True)
        model.realizePosition(state)
        femur = bodyset.get(femur_name) if femur_name != "ground" else model.getGround()
        tal = joints["ankle"][0].getParentFrame()
        return model.getGround().findStationLocationInAnotherFrame(state, tal.getPositionInGround(state), femur).get(0)

    if knee_coord is not None:
        # knee flexion moves the ankle posteriorly (-x of the femur frame, x anterior): this fixes its sign
        sign = 1.0 if ankle_x_in_femur(0.3) < ankle_x_in_femur(-0.3) else -1.0
        value = sign * float(request["knee_rad"])
        lo, hi = knee_coord.getRangeMin(), knee_coord.getRangeMax()
        if not lo - 1e-9 <= value <= hi + 1e-9:
            raise ValueError(f"{where}: knee {request['knee_rad']:.4g} rad of flexion = {knee_coord.getName()} "
                             f"{value:.4g}, outside its range [{lo:.4g}, {hi:.4g}]")
        knee_coord.setValue(state, value, True)
        knee_info = {"coordinate": knee_coord.getName(), "value": value, "flexion_sign": sign}
    model.realizePosition(state)

    def T_tibia(frame):
        return _transform(frame.findTransformBetween(state, tibia))

    bodies = {}
    for name in [need["tibia"], need["talus"], need["calcn"]] + ([toes_name] if toes_name else []) + \
            ([femur_name] if femur_name not in ("ground", need["tibia"]) else []):
        b = bodyset.get(name)
        I = b.getInertia()
        mo, pr = I.getMoments(), I.getProducts()
        com = b.getMassCenter()
        bodies[name] = {"mass": b.getMass(), "com": [com.get(k) for k in range(3)],
                        "inertia": [mo.get(0), mo.get(1), mo.get(2), pr.get(0), pr.get(1), pr.get(2)],
                        "T_tibia_body": T_tibia(b), "meshes": []}
    for comp in model.getComponentsList():
        if comp.getConcreteClassName() != "Mesh":
            continue
        mesh = osim.Mesh.safeDownCast(comp)
        frame = mesh.getFrame()
        base = frame.findBaseFrame().getName()
        if base in bodies:
            sf = mesh.get_scale_factors()
            bodies[base]["meshes"].append({"file": mesh.get_mesh_file(), "scale": [sf.get(k) for k in range(3)],
                                           "T_body_mesh": _transform(frame.findTransformInBaseFrame())})
    joint_out = {}
    delta = 0.2
    for key, (j, c) in joints.items():
        child = j.getChildFrame()
        model.realizePosition(state)
        T0 = T_tibia(child.findBaseFrame())
        origin = T_tibia(child)
        c.setValue(state, delta, False)
        model.realizePosition(state)
        T1 = T_tibia(child.findBaseFrame())
        c.setValue(state, 0.0, False)
        model.realizePosition(state)
        joint_out[key] = {"joint": j.getName(), "coordinate": c.getName(), "class": j.getConcreteClassName(),
                          "origin": [origin[k][3] for k in range(3)], "T0": T0, "T1": T1, "delta": delta,
                          "range": [c.getRangeMin(), c.getRangeMax()]}
    coord_names = {joints["ankle"][1].getName(), joints["subtalar"][1].getName()}
    muscles = []
    ms = model.getMuscles()
    for i in range(ms.getSize()):
        m = ms.get(i)
        path = m.getGeometryPath()
        pps = path.getPathPointSet()
        points, problem = [], None
        for k in range(pps.getSize()):
            pp = pps.get(k)
            cls = pp.getConcreteClassName()
            frame = pp.getParentFrame()
            base = frame.findBaseFrame()
            loc = frame.findStationLocationInAnotherFrame(state, pp.getLocation(state), base)
            if cls == "ConditionalPathPoint":
                cond = osim.ConditionalPathPoint.safeDownCast(pp)
                cname = cond.getCoordinate().getName()
                if cname in coord_names:
                    problem = f"path point {pp.getName()} is active only over a range of {cname}"
                    break
                if not cond.isActive(state):
                    continue
            if cls == "MovingPathPoint":
                moved = []
                for c in (joints["ankle"][1], joints["subtalar"][1]):
                    c.setValue(state, 0.2, False)
                    model.realizePosition(state)
                    moved.append(frame.findStationLocationInAnotherFrame(state, pp.getLocation(state), base))
                    c.setValue(state, 0.0, False)
                model.realizePosition(state)
                if any(max(abs(v.get(n) - loc.get(n)) for n in range(3)) > 1e-12 for v in moved):
                    problem = f"path point {pp.getName()} moves with the ankle or subtalar coordinate"
                    break
            points.append([base.getName(), [loc.get(n) for n in range(3)]])
        muscles.append({"name": m.getName(), "class": m.getConcreteClassName(),
                        "F_max": m.getMaxIsometricForce(), "l_opt": m.getOptimalFiberLength(),
                        "l_ts": m.getTendonSlackLength(), "pennation": m.getPennationAngleAtOptimalFiberLength(),
                        "v_max": m.getMaxContractionVelocity(), "points": points, "problem": problem,
                        "wrapping": path.getWrapSet().getSize() > 0})
    return {"opensim_version": osim.GetVersion(), "model_name": model.getName(), "credits": model.get_credits(),
            "bodies": bodies, "joints": joint_out, "knee": knee_info, "femur": femur_name, "muscles": muscles,
            "tibia": need["tibia"], "talus": need["talus"], "calcn": need["calcn"], "toes": toes_name}


def main(argv) -> int:
    global osim
    try:
        import opensim as osim  # noqa: PLC0415
    except ImportError as exc:  # the caller turns this into its "error:" line
        print(f"opensim not importable: {exc}", file=sys.stderr)
        return 1
    osim.Logger.setLevelString("warn")  # the per-muscle [info] lines are noise on a terminal
    try:
        if argv[1] == "build":
            with open(argv[2], encoding="utf-8") as f:
                result = build(json.load(f), argv[3])
        elif argv[1] == "evaluate":
            with open(argv[2], encoding="utf-8") as f:
                result = evaluate(json.load(f))
        elif argv[1] == "inspect":
            with open(argv[2], encoding="utf-8") as f:
                result = inspect(json.load(f))
        else:
            raise ValueError(f"unknown command {argv[1]!r}")
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises its own error
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
