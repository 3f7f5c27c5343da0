"""The Exudyn multibody model of the foot (thesis Ch 5 as a multibody system), built from an
``AnkleModel`` and the anatomy meshes: the independent second implementation of the dynamics.

Bodies (all in the global anatomical frame G, SI units):
- ground = shank (tibia + fibula meshes as graphics);
- talus: rigid body, massless in the core model; Exudyn needs a mass, so it gets ``talus_mass``
  (default 1e-4 kg) with the inertia of its mesh scaled to that mass (tests show the effect is
  negligible);
- foot (calcaneus .. toes): mass, COM and COM inertia of ``AnkleModel`` (the anatomy's data).
Joints: revolute on the ankle axis (shank-talus) and on the subtalar axis (talus-foot).

Force elements. Every ligament and muscle-tendon unit is one ``ObjectConnectorSpringDamper`` whose
user function returns the element tension. Why one connector and not one spring per segment: the
tension is uniform along a path, (5.22)-(5.23) load each path point with T (u_next - u_prev). For a
segment whose two points lie on the same rigid body the two loads are equal, opposite and collinear,
so they cancel on that body; only a segment between two different bodies loads the bodies. So one
connector on that segment, carrying the tension of the WHOLE path (constant same-body segment
lengths added to its own length), loads every body exactly as (5.22)-(5.23). Paths that change body
more than once (e.g. shank -> talus -> foot) would need several connectors sharing one tension; no
element of the data does this, and the builder refuses such a path with a clear error.

Element states (ligament delta2, muscle l_ce). They are integrated in a pre-step function with a
local implicit update, not as ObjectGenericODE1 coordinates: a generic ODE1 object would have to
read the connector lengths (and the connector its state) through Python calls that the Newton
Jacobian does not see, and the passive fibre dynamics is stiff (time constants ~0.3-2 ms, below the
1 ms step). Instead each connector's force is a function of its own length only, given the state
committed at the start of the step z_n and the step h:
    ligament: damper elongation e = delta1 - delta2, e' = delta1' - delta2' (the core's delta2_rate),
              linearly implicit Euler e_{n+1} = e_n + h e'/(1 - h de'/de);
    muscle:   l_ce' = muscle.fiber_velocity, linearly implicit Euler likewise;
    force     = the core law (ligament.viscoelastic_force / muscle.tendon_force) at (L_{n+1}, z_{n+1}).
That keeps Exudyn's (numerical) connector Jacobian exact and the update L-stable for the stiff
fibre. The pre-step function commits z_{n+1} from the converged lengths. The numbers come from the
same casadi law functions as the core model: each element's update is one casadi Function of
(L, L_dot, z_n, h) built from biomech.ligament / biomech.muscle with the element's parameters. With
``user_functions="symbolic"`` the ligament graphs are translated instruction by instruction into
Exudyn symbolic (C++) user functions (same expression, no hand-written copy; the committed states
live in Exudyn symbolic variables). Muscles stay Python user functions in both modes: Exudyn's
symbolic expressions are trees, so the shared subexpressions of the spline-based fibre law (a DAG of
~1000 casadi instructions) expand exponentially (measured 2.4 ms per evaluation against 26 us for
the casadi call).

Gravity acts on the foot (and the tiny talus). An external wrench [F; M about x_E] acts at the
interaction point on the sole (``set_wrench`` or a wrench function of time).
"""
from __future__ import annotations

import collections
import hashlib
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError, SolverError
from biomech import kinematics, ligament, muscle
from biomech.model import AnkleModel

TALUS_MASS_DEFAULT = 1e-4  # kg; the core model's talus is massless, Exudyn needs a (tiny) mass
SHANK_COLOR = [0.85, 0.82, 0.72, 1.0]
TALUS_COLOR = [0.80, 0.70, 0.55, 1.0]
FOOT_COLOR = [0.90, 0.86, 0.76, 1.0]


# --------------------------------------------------------------------------------------------------
# casadi SX -> Exudyn symbolic translation (the same expression graph, evaluated in C++)
# --------------------------------------------------------------------------------------------------
def casadi_to_esym(fn: ca.Function, inputs):
    """Evaluate the SX Function ``fn`` (scalar inputs and outputs) on Exudyn symbolic values.

    ``inputs`` are esym.Real (or floats), one per scalar input of ``fn``. Returns the list of output
    expressions. Shared subexpressions stay shared Python objects, so the expression tree reuses
    them.
    """
    import exudyn as exu

    esym = exu.symbolic
    if not fn.is_a("SXFunction"):
        fn = fn.expand()
    work = [None] * fn.sz_w()
    outputs = [None] * fn.n_out()
    binary = {
        ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
        ca.OP_DIV: lambda a, b: a / b, ca.OP_POW: lambda a, b: esym.pow(a, b),
        ca.OP_CONSTPOW: lambda a, b: esym.pow(a, b),
        ca.OP_LT: lambda a, b: a < b, ca.OP_LE: lambda a, b: a <= b, ca.OP_EQ: lambda a, b: a == b,
        ca.OP_NE: lambda a, b: a != b,
        ca.OP_FMIN: lambda a, b: esym.min(a, b), ca.OP_FMAX: lambda a, b: esym.max(a, b),
        ca.OP_AND: lambda a, b: esym.IfThenElse(a, esym.IfThenElse(b, esym.Real(1.0), esym.Real(0.0)), esym.Real(0.0)),
        ca.OP_OR: lambda a, b: esym.IfThenElse(a, esym.Real(1.0), esym.IfThenElse(b, esym.Real(1.0), esym.Real(0.0))),
        ca.OP_IF_ELSE_ZERO: lambda c, x: esym.IfThenElse(c, x, esym.Real(0.0)),
        ca.OP_ATAN2: lambda a, b: esym.atan2(a, b),
    }
    unary = {
        ca.OP_NEG: lambda a: -a, ca.OP_EXP: esym.exp, ca.OP_LOG: esym.log, ca.OP_SQRT: esym.sqrt,
        ca.OP_SQ: lambda a: a * a, ca.OP_TWICE: lambda a: 2.0 * a, ca.OP_COS: esym.cos, ca.OP_SIN: esym.sin,
        ca.OP_TAN: esym.tan, ca.OP_FABS: esym.abs, ca.OP_INV: lambda a: 1.0 / a,
        ca.OP_NOT: lambda a: esym.Not(a), ca.OP_ASIN: esym.asin, ca.OP_ACOS: esym.acos, ca.OP_ATAN: esym.atan,
        ca.OP_TANH: esym.tanh, ca.OP_SIGN: esym.sign, ca.OP_FLOOR: esym.floor, ca.OP_CEIL: esym.ceil,
        ca.OP_ASSIGN: lambda a: a,
    }
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        o = fn.instruction_output(k)
        i = fn.instruction_input(k)
        if op == ca.OP_CONST:
            work[o[0]] = esym.Real(float(fn.instruction_constant(k)))
        elif op == ca.OP_INPUT:
            work[o[0]] = inputs[i[0]] if not isinstance(inputs[i[0]], float) else esym.Real(inputs[i[0]])
        elif op == ca.OP_OUTPUT:
            outputs[o[0]] = work[i[0]]
        elif op in binary:
            work[o[0]] = binary[op](work[i[0]], work[i[1]])
        elif op in unary:
            work[o[0]] = unary[op](work[i[0]])
        else:
            raise AnkleRehabError(f"casadi_to_esym: casadi operation {op} in {fn.name()} has no Exudyn symbolic "
                                  "counterpart; use user_functions='python'")
    return outputs


# --------------------------------------------------------------------------------------------------
# element laws (the core model's casadi laws, one Function per element)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ElementLaw:
    """One force element's law for Exudyn: ``step(L, z_n, h) -> (force, z_new)``.

    z is the ligament damper elongation e = delta1 - delta2 (m) or the muscle fibre length l_ce (m).
    """

    name: str
    kind: str
    step: ca.Function = field(repr=False)
    l0: float = 0.0  # ligament rest length (delta1 = L - l0); 0 for muscles

    def delta2(self, L, z):
        """Core state from the Exudyn state (ligaments: delta2 = delta1 - e; muscles: l_ce)."""
        return (np.asarray(L) - self.l0 - np.asarray(z)) if self.kind == "ligament" else np.asarray(z)


def _exponential_update(g, z, L, L_dot, h, g_L=None):
    """z_{n+1} for z' = g(L(t), z) over one step ending at (L, L_dot): g linearised at (L, z_n), L(t)
    linear in time through L with slope L_dot. The linear ODE is then solved exactly (exponential
    integrator with phi functions): exact steady lag of a fast state behind a moving target, and
    e^{J h} -> 0 for very fast states (stable, no ringing). Series near J h = 0 avoid cancellation."""
    J = ca.jacobian(g, z)
    g_L = ca.jacobian(g, L) if g_L is None else g_L
    x = J * h
    small = ca.fabs(x) < 1e-3
    x_safe = ca.if_else(small, 1.0, x)
    phi1 = ca.if_else(small, 1.0 + x / 2.0 + x * x / 6.0, (ca.exp(x_safe) - 1.0) / x_safe)
    phi2 = ca.if_else(small, 0.5 + x / 6.0 + x * x / 24.0, (ca.exp(x_safe) - 1.0 - x_safe) / (x_safe * x_safe))
    c0 = g - g_L * L_dot * h
    c1 = g_L * L_dot
    return z + phi1 * c0 * h + phi2 * c1 * h * h


def element_laws(model: AnkleModel, p=None, activation=None) -> list[ElementLaw]:
    """Per-element update laws built from biomech.ligament / biomech.muscle (model order:
    ligaments, then muscles). ``activation`` (n_mus,) is held constant (default 0, passive).

    Each law is ``step(L, L_dot, z_n, h) -> (force, z_new)`` for one step of length h ending at path
    length L and rate L_dot (see ``_exponential_update``); h = 0 gives the force at the state z_n.
    """
    p = model.p_nominal if p is None else np.asarray(p, float)
    activation = np.zeros(model.n_mus) if activation is None else np.asarray(activation, float)
    if activation.shape != (model.n_mus,) or not np.all((activation >= 0) & (activation <= 1)):
        raise AnkleRehabError(f"activation: expected {model.n_mus} values in [0, 1], got {activation!r}")
    F_cap = model.constants.force_cap_N
    eps_ref = model.constants.relaxation_reference_strain
    L, L_dot, z, h = ca.SX.sym("L"), ca.SX.sym("L_dot"), ca.SX.sym("z"), ca.SX.sym("h")
    laws = []
    for k, name in enumerate(model.ligament_names):
        l0, A, B = (float(v) for v in model.parameters.pick(p, "ligaments", name, ("rest_length_m", "A_N", "B")))
        lam = float(model.lambda1[k])
        c2 = float(ligament.c2_from_relaxation_time(float(model.relaxation_time[k]), l0, A, B, lam, eps_ref))
        delta1 = L - l0
        # e' = delta1' - delta2' with the core's state equation (5.6) (its delta1' cancels exactly)
        e_dot = -ligament.delta2_rate(ca.SX(0.0), delta1 - z, l0, A, B, lam, c2, F_thres=F_cap)
        e_new = _exponential_update(e_dot, z, L, L_dot, h)
        force = ligament.viscoelastic_force(delta1, delta1 - e_new, l0, A, B, lam, F_thres=F_cap)
        laws.append(ElementLaw(name, "ligament", ca.Function(f"lig_{name}", [L, L_dot, z, h], [force, e_new],
                                                             ["L", "L_dot", "z", "h"], ["force", "z_new"]), l0))
    for m, name in enumerate(model.muscle_names):
        F_max, l_ts, l_opt, penn = (float(v) for v in model.parameters.pick(
            p, "muscles", name, ("F_max_N", "tendon_slack_length_m", "optimal_fiber_length_m", "pennation_rad")))
        v_max = float(model.muscle_vmax[m]) * l_opt
        v = muscle.fiber_velocity(L, z, float(activation[m]), F_max, l_opt, l_ts, penn, v_max)
        l_new = _exponential_update(v, z, L, L_dot, h)
        force = muscle.tendon_force(L, l_new, F_max, l_ts, penn)
        laws.append(ElementLaw(name, "muscle", ca.Function(f"mus_{name}", [L, L_dot, z, h], [force, l_new],
                                                           ["L", "L_dot", "z", "h"], ["force", "z_new"])))
    return laws


# --------------------------------------------------------------------------------------------------
# the compiled force path: all elements in one native casadi Function, applied as joint torques
# --------------------------------------------------------------------------------------------------
FORCE_PATHS = ("python", "symbolic", "compiled")
CACHE_DIR_ENV = "ANKLEREHAB_CASADI_CACHE"


def _cache_dir(directory=None):
    """``directory``, else the legacy $ANKLEREHAB_CASADI_CACHE, else None (the shared cache of
    ``anklecore.compiled``)."""
    import os

    return directory if directory is not None else os.environ.get(CACHE_DIR_ENV) or None


def compile_native(fn: ca.Function, directory=None, flags=("-O2", "-fPIC", "-shared")):
    """The cached shared library of ``fn`` (``anklecore.compiled``; a changed model or parameter
    set compiles anew). Returns the library path, or None (with a logged notice) when no C compiler
    works here: callers then use ``fn`` itself."""
    from anklecore.compiled import CompileError, compile_library, note_fallback

    try:
        return compile_library(fn, cache_dir=_cache_dir(directory), flags=flags)
    except CompileError as exc:
        note_fallback(fn.name(), exc)
        return None


class _NativeCall:
    """Calls a dense code-generated Function through ctypes into preallocated numpy buffers (a few
    microseconds; casadi's own Python call converts every argument to DM, ~20-50 us). Outputs are
    views on the buffers, overwritten by the next call. Falls back to the casadi Function when the
    library is None."""

    def __init__(self, fn: ca.Function, library):
        from anklecore.compiled import NativeFunction

        self.fn = fn
        self.native = library is not None
        if self.native:
            self._call = nat = NativeFunction(fn, library)
            self.ins, self.outs, self.views = nat.inputs, nat.outputs, nat.output_views
            # the raw ctypes handles under their former names, for callers that call them directly
            self._lib, self._f, (self._arg, self._res, self._iw, self._w, _) = nat._lib, nat.raw_call, nat.raw_args
        else:
            self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
            self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
            self.views = [r.reshape(fn.size_out(i), order="F") for i, r in enumerate(self.outs)]
        self.shapes = [fn.size_out(i) for i in range(fn.n_out())]

    def __call__(self):
        """Evaluate with the current contents of ``self.ins``; returns the output views."""
        if self.native:
            return self._call.evaluate()
        # call() always returns a list (a one-output Function called directly returns the DM itself)
        args = [ca.DM(self.fn.sparsity_in(i), b) for i, b in enumerate(self.ins)]
        for buf, v in zip(self.outs, self.fn.call(args)):
            buf[:] = np.asarray(ca.densify(v)).ravel(order="F")
        return self.views


class CompiledJointForces:
    """All ligament and muscle forces of the foot as joint torques, from the core model's expressions.

    ``f_joint(q, qd, z, h) -> (Q (2), z_new, T, L, L_dot)``: path lengths and moment arms from
    ``model.f_lengths`` / ``model.f_moment_arms``, the element updates (exponential step of the stiff
    element states, ``element_laws``) and Q = R^T T, the generalised joint forces (5.45).

    Exudyn side: the joint angles are exact functions of the talus and foot node coordinates (Rxyz):
    theta_a = angle of R_talus about the ankle axis, theta_s = angle of R_talus^T R_foot about the
    (neutral) subtalar axis, each atan2(a . vex(R), (tr R - 1)/2). The 12 node generalised forces
    are f = (d theta / d x)^T Q (the virtual work of the two joint torques), with the exact Jacobian
    (df/dx, df/dxd) by casadi AD. Both go to one ObjectGenericODE2 on the two nodes: one native call
    per Newton residual (and one per Jacobian update), instead of ~21 connector user functions plus
    their finite-difference Jacobians.
    """

    def __init__(self, model: AnkleModel, laws, p, directory=None):
        n = len(laws)
        axes = model.axes
        q, qd, z, h = ca.SX.sym("q", 2), ca.SX.sym("qd", 2), ca.SX.sym("z", n), ca.SX.sym("h")
        L_lig, L_mus = model.f_lengths(q, ca.DM(p))
        R_lig, R_mus = model.f_moment_arms(q, ca.DM(p))
        L, R = ca.vertcat(L_lig, L_mus), ca.vertcat(R_lig, R_mus)
        L_dot = -R @ qd
        outs = [law.step(L[k], L_dot[k], z[k], h) for k, law in enumerate(laws)]
        T = ca.vertcat(*[o[0] for o in outs])
        z_new = ca.vertcat(*[o[1] for o in outs])
        Q = R.T @ T
        self.f_joint = ca.Function("foot_joint_forces", [q, qd, z, h], [Q, z_new, T, L, L_dot],
                                   ["q", "qd", "z", "h"], ["Q", "z_new", "T", "L", "L_dot"])

        x, xd = ca.SX.sym("x", 12), ca.SX.sym("xd", 12)  # talus [u, Rxyz], foot [u, Rxyz]
        R_t = kinematics.rotation_xyz(x[3:6])
        R_f = kinematics.rotation_xyz(x[9:12])

        def angle_about(Rm, axis):
            vex = 0.5 * ca.vertcat(Rm[2, 1] - Rm[1, 2], Rm[0, 2] - Rm[2, 0], Rm[1, 0] - Rm[0, 1])
            return ca.atan2(ca.dot(ca.DM(axis), vex), 0.5 * (ca.trace(Rm) - 1.0))

        theta = ca.vertcat(angle_about(R_t, axes.axis_ankle_G), angle_about(R_t.T @ R_f, axes.axis_subtalar_G))
        G = ca.jacobian(theta, x)  # 2 x 12
        theta_dot = G @ xd
        Qx, z_x, T_x, L_x, Ld_x = self.f_joint(theta, theta_dot, z, h)
        f = G.T @ Qx
        dense = ca.densify
        self.f_nodes = ca.Function("foot_node_forces", [x, xd, z, h],
                                   [dense(f), dense(z_x), dense(T_x), dense(L_x), dense(Ld_x), dense(theta),
                                    dense(theta_dot)], ["x", "xd", "z", "h"],
                                   ["f", "z_new", "T", "L", "L_dot", "q", "qd"])
        self.f_nodes_jac = ca.Function("foot_node_forces_jac", [x, xd, z, h],
                                       [dense(ca.jacobian(f, x)), dense(ca.jacobian(f, xd))],
                                       ["x", "xd", "z", "h"], ["df_dx", "df_dxd"])
        self.call = _NativeCall(self.f_nodes, compile_native(self.f_nodes, directory))
        self.call_jac = _NativeCall(self.f_nodes_jac, compile_native(self.f_nodes_jac, directory))
        self.native = self.call.native and self.call_jac.native

    def evaluate(self, x, xd, z, h):
        """(f, z_new, T, L, L_dot, q, qd) as views on the output buffers (copy to keep)."""
        ins = self.call.ins
        ins[0][:] = x
        ins[1][:] = xd
        ins[2][:] = z
        ins[3][0] = h
        return self.call()

    def jacobian(self, x, xd, z, h):
        ins = self.call_jac.ins
        ins[0][:] = x
        ins[1][:] = xd
        ins[2][:] = z
        ins[3][0] = h
        return self.call_jac()


class _BoundedCache:
    """The last ``size`` values by key (least recently used dropped). Keys are content hashes (the
    model's ``data_hash``, the parameter values), so equal models built separately share an entry
    and no key can be reused by another object."""

    def __init__(self, size: int):
        self.size = size
        self._data = collections.OrderedDict()

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        self._data.clear()

    def get_or_build(self, key, build):
        hit = self._data.get(key)
        if hit is None:
            hit = self._data[key] = build()
            while len(self._data) > self.size:
                self._data.popitem(last=False)
        else:
            self._data.move_to_end(key)
        return hit


def _content_key(model: AnkleModel, p, activation, *extra) -> tuple:
    p = model.p_nominal if p is None else p
    act = np.zeros(model.n_mus) if activation is None else np.asarray(activation, float)
    digest = hashlib.sha256(np.ascontiguousarray(np.asarray(p, float)).tobytes() + np.ascontiguousarray(act).tobytes())
    return (model.data_hash, digest.hexdigest(), *extra)


_LAWS_CACHE = _BoundedCache(16)
_COMPILED_CACHE = _BoundedCache(8)


def _element_laws_cached(model: AnkleModel, p, activation):
    """(element_laws(model, p, activation), elements_step): all elements in one Function (the same
    per-element graphs) for the per-step commit and logging. Built once per (model data, p,
    activation) and kept for the last few (building them takes ~0.1 s, and the plant builds a new
    foot at every reset); the laws are immutable casadi Functions, so feet can share them."""

    def build():
        laws = element_laws(model, p, activation)
        n = len(laws)
        Lv, Ldv, zv, hs = ca.SX.sym("L", n), ca.SX.sym("L_dot", n), ca.SX.sym("z", n), ca.SX.sym("h")
        outs = [law.step(Lv[k], Ldv[k], zv[k], hs) for k, law in enumerate(laws)]
        step_all = ca.Function("elements_step", [Lv, Ldv, zv, hs],
                               [ca.vertcat(*[o[0] for o in outs]), ca.vertcat(*[o[1] for o in outs])])
        return laws, step_all

    return _LAWS_CACHE.get_or_build(_content_key(model, p, activation), build)


def compiled_joint_forces(model: AnkleModel, laws, p, activation, directory=None) -> CompiledJointForces:
    """CompiledJointForces for (model data, p, activation), built once per process and kept for the
    last few (the code generation alone takes ~0.4 s; the plant builds a new foot at every reset)."""
    return _COMPILED_CACHE.get_or_build(_content_key(model, p, activation, str(directory)),
                                        lambda: CompiledJointForces(model, laws, p, directory))


# --------------------------------------------------------------------------------------------------
# the multibody foot
# --------------------------------------------------------------------------------------------------
@dataclass
class ElementConnector:
    name: str
    kind: str
    index: int  # element index in model order
    connector: object  # exudyn ObjectIndex
    length_offset: float  # constant (same-body) segment lengths added to the connector length
    segment: tuple  # (point index i, i+1) of the spanning segment


def _spanning_segment(path) -> int:
    changes = [i for i in range(len(path.bodies) - 1) if path.bodies[i] != path.bodies[i + 1]]
    if len(changes) != 1:
        raise AnkleRehabError(
            f"element {path.name}: its path changes body {len(changes)} times ({' -> '.join(path.bodies)}); "
            "the Exudyn model supports paths with exactly one body change (one loaded segment)")
    return changes[0]


def _points_G0(model: AnkleModel, path, p) -> np.ndarray:
    pts = np.array(path.points_G0, float)
    if path.kind == "ligament":  # end points are model parameters (attachment sensitivity)
        pts[0] = model.parameters.pick(p, "ligaments", path.name, tuple(f"origin_{a}_m" for a in "xyz"))
        pts[-1] = model.parameters.pick(p, "ligaments", path.name, tuple(f"insertion_{a}_m" for a in "xyz"))
    return pts


class ExudynFoot:
    """The multibody foot in an Exudyn MainSystem (see the module docstring).

    Build with ``ExudynFoot(model, ...)`` (own SystemContainer) or ``ExudynFoot.add_to(mbs, model,
    ...)`` to embed it in a larger system (the coupled plant). Frames: everything in G; ground = shank.
    """

    def __init__(self, model: AnkleModel, *, anatomy=None, p=None, activation=None, q0=(0.0, 0.0), delta2_0=None,
                 l_ce0=None, gravity_G=None, talus_mass: float = TALUS_MASS_DEFAULT,
                 user_functions: str = "python", wrench_function=None, graphics: bool = True, mbs=None,
                 force_path: str | None = None, cache_dir=None, force_object: bool = True):
        """``q0``: initial joint angles (rad), at rest; ``delta2_0`` (default 0) and ``l_ce0`` (default:
        static passive fibre lengths at q0) the initial element states in the core convention;
        ``gravity_G`` defaults to the model's; ``wrench_function(t) -> (6,)`` or ``set_wrench`` give the
        external wrench [F (N); M about x_E (N m)] in G; ``mbs`` embeds the foot in an existing system.
        ``force_path``: "python" / "symbolic" (one connector per element, user functions of that kind;
        default: ``user_functions``) or "compiled" (all elements in one compiled casadi Function applied
        as joint torques, see ``CompiledJointForces``; ``cache_dir`` holds the compiled library;
        ``force_object=False``: the owner applies ``compiled_callbacks()`` in its own object)."""
        import exudyn as exu

        if user_functions not in ("python", "symbolic"):
            raise AnkleRehabError(f"user_functions = {user_functions!r}; allowed: python, symbolic")
        force_path = user_functions if force_path is None else force_path
        if force_path not in FORCE_PATHS:
            raise AnkleRehabError(f"force_path = {force_path!r}; allowed: {', '.join(FORCE_PATHS)}")
        self.force_path = force_path
        self.cache_dir = cache_dir
        self.force_object = bool(force_object)
        if not (np.isfinite(talus_mass) and talus_mass > 0):
            raise AnkleRehabError(f"talus_mass = {talus_mass!r} kg; must be > 0 (Exudyn needs a mass)")
        self.exu = exu
        self.model = model
        self.p = model.p_nominal if p is None else np.asarray(p, float)
        self.user_functions = force_path if force_path != "compiled" else user_functions
        self.q0 = model.check_pose(q0, "initial pose q0")
        self.gravity_G = np.asarray(model.gravity_G if gravity_G is None else gravity_G, float)
        if self.gravity_G.shape != (3,) or not np.all(np.isfinite(self.gravity_G)):
            raise AnkleRehabError(f"gravity_G: expected 3 finite values (m/s^2), got {gravity_G!r}")
        self.talus_mass = float(talus_mass)
        self._activation = np.zeros(model.n_mus) if activation is None else np.asarray(activation, float)
        self.laws, self._step_all = _element_laws_cached(model, self.p, activation)
        self.n_el = len(self.laws)
        if mbs is None:
            self.SC = exu.SystemContainer()
            self.mbs = self.SC.AddSystem()
        else:
            self.SC, self.mbs = None, mbs
        self._wrench = np.zeros(6)
        self._wrench_function = wrench_function
        self._static_mode = False
        self._build(anatomy, graphics)
        self._init_states(delta2_0, l_ce0)

    # ---- construction ---------------------------------------------------------------------
    def _build(self, anatomy, graphics: bool) -> None:
        exu = self.exu
        import exudyn.graphics as gfx
        from exudyn.utilities import RigidBodyInertia

        mbs, model, axes = self.mbs, self.model, self.model.axes
        if graphics and anatomy is None:
            from geometry.anatomy import load_default_anatomy

            anatomy = model.anatomy or load_default_anatomy(side=model.side, knee_angle=model.constants.knee_angle)
        self.anatomy = anatomy

        self.graphics = {}  # bone -> Exudyn graphics data (body frame), kept for inspection

        def mesh_graphics(bones, origin_G, color):
            if anatomy is None:
                return []
            out = []
            for bone in bones:
                mesh = anatomy.mesh_G(bone)
                self.graphics[bone] = gfx.FromPointsAndTrigs(np.asarray(mesh.vertices) - origin_G, np.asarray(mesh.faces), color)
                out.append(self.graphics[bone])
            return out

        self.ground = mbs.CreateGround(graphicsDataList=mesh_graphics(("tibia", "fibula"), np.zeros(3), SHANK_COLOR))

        # Talus: tiny mass at the ankle centre with a scaled mesh inertia (body frame = G at neutral).
        self.talus_ref_G = np.asarray(axes.point_ankle_G, float)
        if anatomy is not None:
            tmesh = anatomy.mesh_G("talus")
            I_talus = np.asarray(tmesh.moment_inertia) * (self.talus_mass / max(tmesh.mass, 1e-30))
            I_talus = I_talus + np.eye(3) * 1e-3 * np.trace(I_talus)  # keep it positive definite
        else:
            I_talus = np.eye(3) * self.talus_mass * 0.02 ** 2
        self.foot_ref_G = np.asarray(model.foot_com_G0, float)
        # Initial pose from the joint angles q0 (rotations about the axes: the joint definition).
        R_talus0 = np.asarray(ca.DM(axes.R_G_talus(self.q0)))
        R_foot0 = np.asarray(ca.DM(axes.R_G_foot(self.q0)))
        x_talus0 = np.asarray(ca.DM(axes.transform_point_talus(self.q0, self.talus_ref_G))).ravel()
        x_foot0 = np.asarray(ca.DM(axes.transform_point_foot(self.q0, self.foot_ref_G))).ravel()
        node_type = exu.NodeType.RotationRxyz  # 6 coordinates per body, no Euler-parameter constraint
        self.talus = mbs.CreateRigidBody(
            inertia=RigidBodyInertia(mass=self.talus_mass, inertiaTensor=I_talus, com=[0, 0, 0], inertiaTensorAtCOM=True),
            referencePosition=list(self.talus_ref_G), referenceRotationMatrix=np.eye(3),
            initialDisplacement=list(x_talus0 - self.talus_ref_G), initialRotationMatrix=R_talus0,
            gravity=list(self.gravity_G), nodeType=node_type,
            graphicsDataList=mesh_graphics(("talus",), self.talus_ref_G, TALUS_COLOR))
        self.foot = mbs.CreateRigidBody(
            inertia=RigidBodyInertia(mass=model.foot_mass, inertiaTensor=np.asarray(model.foot_inertia_G0, float),
                                     com=[0, 0, 0], inertiaTensorAtCOM=True),
            referencePosition=list(self.foot_ref_G), referenceRotationMatrix=np.eye(3),
            initialDisplacement=list(x_foot0 - self.foot_ref_G), initialRotationMatrix=R_foot0,
            gravity=list(self.gravity_G), nodeType=node_type,
            graphicsDataList=mesh_graphics(("foot", "toes"), self.foot_ref_G, FOOT_COLOR))
        self.foot_node = mbs.GetObject(self.foot)["nodeNumber"]
        self.talus_node = mbs.GetObject(self.talus)["nodeNumber"]
        self.ankle_joint = mbs.CreateRevoluteJoint(itemNumbers=[self.ground, self.talus], position=list(axes.point_ankle_G),
                                                   axis=list(axes.axis_ankle_G), useGlobalFrame=True)
        self.subtalar_joint = mbs.CreateRevoluteJoint(itemNumbers=[self.talus, self.foot], position=list(axes.point_subtalar_G),
                                                      axis=list(axes.axis_subtalar_G), useGlobalFrame=True)
        bodies = {"shank": (self.ground, np.zeros(3)), "talus": (self.talus, self.talus_ref_G),
                  "foot": (self.foot, self.foot_ref_G)}

        # Force elements: one connector on the spanning segment carrying the whole path's tension.
        self.elements: list[ElementConnector] = []
        self._z = np.zeros(self.n_el)  # committed states z_n
        self._t_n = 0.0
        self._sym_keep = []  # symbolic user functions must stay alive
        if self.force_path == "compiled":
            self._build_compiled(model)
        elif self.user_functions == "symbolic":
            esym = exu.symbolic
            # one named Real per element (indexing a named esym.Vector inside a traced function crashed)
            self._sym_z = [esym.Real(f"z_committed_{k}", 0.0) for k in range(self.n_el)]
            self._sym_tn = esym.Real("t_committed", 0.0)
            self._sym_hscale = esym.Real("h_scale", 1.0)
        paths = {pth.name: pth for pth in model.paths}
        for k, law in enumerate(self.laws if self.force_path != "compiled" else ()):
            pth = paths[law.name]
            pts = _points_G0(model, pth, self.p)
            i = _spanning_segment(pth)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            offset = float(seg.sum() - seg[i])  # same-body segments: constant lengths
            (b0, r0), (b1, r1) = bodies[pth.bodies[i]], bodies[pth.bodies[i + 1]]
            symbolic = self.user_functions == "symbolic" and law.kind == "ligament"
            uf = 0 if symbolic else self._python_uf(k, law, offset)
            conn = mbs.CreateSpringDamper(itemNumbers=[b0, b1], localPosition0=list(pts[i] - r0),
                                          localPosition1=list(pts[i + 1] - r1), referenceLength=0.0,
                                          springForceUserFunction=uf, show=True, drawSize=0.002,
                                          color=[0.8, 0.1, 0.1, 1] if law.kind == "ligament" else [0.1, 0.2, 0.8, 1])
            if symbolic:
                sym = self._symbolic_uf(k, law, offset, conn)
                self._sym_keep.append(sym)
                mbs.SetObjectParameter(conn, "springForceUserFunction", sym)
            self.elements.append(ElementConnector(law.name, law.kind, k, conn, offset, (i, i + 1)))

        # External wrench at the interaction point on the sole (global components).
        self.x_E0 = np.asarray(model.x_E0, float)

        def force_uf(mbs_, t, load):
            return list(self._current_wrench(t)[:3])

        def torque_uf(mbs_, t, load):
            return list(self._current_wrench(t)[3:])

        # Constant loads (set by set_wrench) unless a wrench function is given: no Python call per residual.
        timed = self._wrench_function is not None
        self.wrench_force = mbs.CreateForce(itemNumber=self.foot, localPosition=list(self.x_E0 - self.foot_ref_G),
                                            loadVector=[0.0, 0.0, 0.0], loadVectorUserFunction=force_uf if timed else 0,
                                            bodyFixed=False)
        self.wrench_torque = mbs.CreateTorque(itemNumber=self.foot, loadVector=[0.0, 0.0, 0.0],
                                              loadVectorUserFunction=torque_uf if timed else 0, bodyFixed=False)

    def _build_compiled(self, model) -> None:
        """force_path="compiled": one ObjectGenericODE2 on the talus and foot nodes whose force and
        Jacobian user functions are native calls (CompiledJointForces). Why not CreateTorque loads or
        torsional spring-dampers: loads carry no Jacobian (the stiff ligaments need it for Newton) and
        each spring would be its own Python call with a finite-difference Jacobian."""
        from exudyn.itemInterface import ObjectGenericODE2

        self.joint_forces = compiled_joint_forces(model, self.laws, self.p, self._activation, self.cache_dir)
        self._x_buf, self._xd_buf = np.zeros(12), np.zeros(12)
        if not self.force_object:
            return
        forces, jacobian = self.compiled_callbacks()

        def force_uf(mbs_, t, itemNumber, q, q_t):
            return forces(q, q_t, t)

        def jac_uf(mbs_, t, itemNumber, q, q_t, fODE2, fODE2_t):
            Jx, Jxd = jacobian(q, q_t, t)
            return -(fODE2 * Jx + fODE2_t * Jxd)  # Exudyn's sign: Jacobian of the negative force

        zeros = np.zeros((12, 12))
        self.force_object = self.mbs.AddObject(ObjectGenericODE2(
            nodeNumbers=[self.talus_node, self.foot_node], massMatrix=zeros, stiffnessMatrix=zeros,
            dampingMatrix=zeros, forceUserFunction=force_uf, jacobianUserFunction=jac_uf))

    def compiled_callbacks(self):
        """(forces(x, xd, t) -> f (12,), jacobian(x, xd, t) -> (df/dx, df/dxd)) on the talus + foot
        node coordinates [talus (6), foot (6)], with the committed element states (returned arrays
        are reused buffers)."""
        jf = self.joint_forces
        f_buf = jf.call.outs[0]

        def forces(x, xd, t):
            jf.evaluate(x, xd, self._z, 0.0 if self._static_mode else t - self._t_n)
            return f_buf

        def jacobian(x, xd, t):
            return jf.jacobian(x, xd, self._z, 0.0 if self._static_mode else t - self._t_n)

        return forces, jacobian

    def _node_coordinates(self, configuration=None):
        out = self.exu.OutputVariableType
        cfg = self.exu.ConfigurationType.Current if configuration is None else configuration
        get, x, xd = self.mbs.GetNodeOutput, self._x_buf, self._xd_buf
        x[:6], x[6:] = get(self.talus_node, out.Coordinates, configuration=cfg), get(self.foot_node, out.Coordinates, configuration=cfg)
        xd[:6], xd[6:] = (get(self.talus_node, out.Coordinates_t, configuration=cfg),
                          get(self.foot_node, out.Coordinates_t, configuration=cfg))
        return x, xd

    def _compiled_eval(self, h, configuration=None):
        x, xd = self._node_coordinates(configuration)
        return self.joint_forces.evaluate(x, xd, self._z, h)

    def _python_uf(self, k, law, offset):
        step = law.step
        z = self._z  # the committed-state array (updated in place)

        def uf(mbs, t, itemNumber, deltaL, deltaL_t, stiffness, damping, force):
            h = 0.0 if self._static_mode else t - self._t_n
            return float(step(offset + deltaL, deltaL_t, z[k], h)[0])

        return uf

    def _symbolic_uf(self, k, law, offset, conn):
        from exudyn.utilities import CreateSymbolicUserFunction

        zvec, tn, hscale = self._sym_z, self._sym_tn, self._sym_hscale

        def uf(mbs, t, itemNumber, deltaL, deltaL_t, stiffness, damping, force):
            h = (t - tn) * hscale
            return casadi_to_esym(law.step, [deltaL + offset, deltaL_t, zvec[k], h])[0]

        return CreateSymbolicUserFunction(self.mbs, uf, "springForceUserFunction", conn)

    def _current_wrench(self, t):
        if self._wrench_function is not None:
            return np.asarray(self._wrench_function(t), float)
        return self._wrench

    def _init_states(self, delta2_0, l_ce0) -> None:
        q = self.q0
        L_lig, L_mus = (np.asarray(v).ravel() for v in self.model.f_lengths(q, self.p))
        L = np.concatenate([L_lig, L_mus])
        d2 = np.zeros(self.model.n_lig) if delta2_0 is None else np.asarray(delta2_0, float)
        lce = np.asarray(self.model.f_static_lce(q, self.p)).ravel() if l_ce0 is None else np.asarray(l_ce0, float)
        if d2.shape != (self.model.n_lig,) or lce.shape != (self.model.n_mus,):
            raise AnkleRehabError(f"initial states: expected delta2 ({self.model.n_lig},) and l_ce ({self.model.n_mus},), "
                                  f"got {d2.shape} and {lce.shape}")
        for law, Lk, k in zip(self.laws, L, range(self.n_el)):
            self._z[k] = (Lk - law.l0 - d2[k]) if law.kind == "ligament" else lce[k - self.model.n_lig]
        self._sync_symbolic()

    def _sync_symbolic(self) -> None:
        if self.force_path == "symbolic":
            for var, value in zip(self._sym_z, self._z):
                var.SetValue(float(value))
            self._sym_tn.SetValue(float(self._t_n))
            self._sym_hscale.SetValue(0.0 if self._static_mode else 1.0)

    # ---- state handling ---------------------------------------------------------------------
    def connector_lengths(self) -> np.ndarray:
        """Current total path lengths (m) from Exudyn's connector distances."""
        if self.force_path == "compiled":
            return self._compiled_eval(0.0)[3].ravel().copy()
        dist = self.exu.OutputVariableType.Distance
        return np.array([self.mbs.GetObjectOutput(e.connector, dist) + e.length_offset for e in self.elements])

    def connector_lengths_rates(self, configuration=None) -> tuple[np.ndarray, np.ndarray]:
        """(L (m), L_dot (m/s)) of every path from Exudyn's connector displacement and velocity."""
        if self.force_path == "compiled":
            res = self._compiled_eval(0.0, configuration)
            return res[3].ravel().copy(), res[4].ravel().copy()
        out, get = self.exu.OutputVariableType, self.mbs.GetObjectOutput
        cfg = self.exu.ConfigurationType.Current if configuration is None else configuration
        L, Ld = np.empty(self.n_el), np.empty(self.n_el)
        for k, e in enumerate(self.elements):
            d = np.asarray(get(e.connector, out.Displacement, configuration=cfg))
            v = np.asarray(get(e.connector, out.Velocity, configuration=cfg))
            n = float(np.linalg.norm(d))
            L[k], Ld[k] = n + e.length_offset, float(d @ v) / n
        return L, Ld

    def commit_states(self, t: float, configuration=None) -> None:
        """Advance the committed states to time t with the converged lengths of ``configuration``
        (default: current; the pre-step function uses the start-of-step state)."""
        h = 0.0 if self._static_mode else t - self._t_n
        if h > 0.0 and self.force_path == "compiled":
            self._z[:] = self._compiled_eval(h, configuration)[1].ravel()
        elif h > 0.0:
            L, Ld = self.connector_lengths_rates(configuration)
            self._z[:] = np.asarray(self._step_all(L, Ld, self._z, h)[1]).ravel()
        self._t_n = float(t)
        self._sync_symbolic()

    def reset_time(self, t: float = 0.0) -> None:
        self._t_n = float(t)
        self._sync_symbolic()

    def set_static_mode(self, on: bool) -> None:
        """Static solves: states frozen (h = 0), the forces are the elastic laws at the committed state."""
        self._static_mode = bool(on)
        self._sync_symbolic()

    def set_wrench(self, w) -> None:
        w = np.asarray(w, float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise AnkleRehabError(f"wrench: expected 6 finite values [F (N); M (N m)], got {w!r}")
        self._wrench[:] = w
        if self._wrench_function is None:
            self.mbs.SetLoadParameter(self.wrench_force, "loadVector", list(w[:3]))
            self.mbs.SetLoadParameter(self.wrench_torque, "loadVector", list(w[3:]))

    def element_forces(self) -> np.ndarray:
        """Current element tensions (N), model order, from the same laws at the committed state."""
        if self.force_path == "compiled":
            return self._compiled_eval(0.0)[2].ravel().copy()
        L = self.connector_lengths()  # h = 0: the state committed for the current time
        return np.asarray(self._step_all(L, np.zeros(self.n_el), self._z, 0.0)[0]).ravel()

    def core_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(delta2 (n_lig,), l_ce (n_mus,)) in the core model's state convention."""
        L = self.connector_lengths()
        z = np.array([law.delta2(L[k], self._z[k]) for k, law in enumerate(self.laws)])
        return z[: self.model.n_lig], z[self.model.n_lig:]

    def foot_rotation(self) -> np.ndarray:
        return np.asarray(self.mbs.GetNodeOutput(self.foot_node, self.exu.OutputVariableType.RotationMatrix)).reshape(3, 3)

    def foot_euler_xyz(self) -> np.ndarray:
        return kinematics.euler_xyz_from_R_np(self.foot_rotation())

    def joint_angles(self) -> np.ndarray:
        """(theta_a, theta_s) from the Exudyn foot rotation (closed-form biaxial inverse)."""
        return self.model.axes.joint_angles(self.foot_rotation())

    def interaction_point(self) -> np.ndarray:
        return np.asarray(self.mbs.GetObjectOutputBody(self.foot, self.exu.OutputVariableType.Position,
                                                       localPosition=list(self.x_E0 - self.foot_ref_G)))

    def state_time(self) -> float:
        """Time of the converged start-of-step state (inside a pre-step function)."""
        return float(self.mbs.systemData.GetTime(self.exu.ConfigurationType.StartOfStep))

    def pre_step(self, mbs, t) -> bool:
        # Exudyn calls the pre-step function with the END time of the coming step; the converged
        # state of the previous step is still the current configuration, at the start-of-step time.
        self.commit_states(self.state_time())
        return True


# --------------------------------------------------------------------------------------------------
# runs on the foot alone
# --------------------------------------------------------------------------------------------------
def _settings(exu, duration, step, sample_period, spectral_radius=0.8):
    s = exu.SimulationSettings()
    s.timeIntegration.endTime = float(duration)
    s.timeIntegration.numberOfSteps = int(round(duration / step))
    s.timeIntegration.verboseMode = 0
    s.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
    s.timeIntegration.newton.useModifiedNewton = True
    s.solution.file.write = False  # Exudyn 1.13 names (the old ones warn)
    s.solution.sensors.writePeriod = float(sample_period)
    s.show.statistics = False
    s.show.computationTime = False
    return s


@dataclass(frozen=True)
class FootRun:
    """Sampled Exudyn run: time, foot XYZ Euler angles (rad), joint angles q (rad), element tensions (N)."""

    time: np.ndarray
    euler_xyz: np.ndarray
    q: np.ndarray
    tensions: np.ndarray


def simulate_foot(foot: ExudynFoot, duration: float, step: float = 1e-3, sample_period: float = 0.01,
                  solver: str = "GeneralizedAlpha") -> FootRun:
    """Integrate the foot alone (wrench from its wrench function) from t = 0, sampled every
    ``sample_period`` (a multiple of ``step``)."""
    exu, mbs = foot.exu, foot.mbs
    if not (duration > 0 and step > 0 and sample_period >= step):
        raise AnkleRehabError(f"simulate_foot: duration {duration} s, step {step} s, sample period {sample_period} s; "
                              "need duration > 0, step > 0, sample period >= step")
    foot.set_static_mode(False)
    foot.reset_time(0.0)
    samples = []
    every = max(1, int(round(sample_period / step)))
    count = [0]

    def pre(mbs_, t):
        # sample the converged state at the start of each step (t is the coming step's end time)
        t_state = foot.state_time()
        foot.commit_states(t_state)
        if count[0] % every == 0:
            samples.append((t_state, foot.foot_rotation(), foot.element_forces()))
        count[0] += 1
        return True

    mbs.SetPreStepUserFunction(pre)
    mbs.Assemble()
    try:
        mbs.SolveDynamic(_settings(exu, duration, step, sample_period), solverType=getattr(exu.DynamicSolverType, solver))
    except Exception as exc:  # Exudyn raises plain RuntimeError/ValueError on Newton failure
        raise SolverError(f"Exudyn foot simulation failed: {exc}") from exc
    foot.commit_states(duration)
    samples.append((duration, foot.foot_rotation(), foot.element_forces()))
    t = np.array([s[0] for s in samples])
    R = np.array([s[1] for s in samples])
    q = np.array([foot.model.axes.joint_angles(Ri) for Ri in R])
    return FootRun(t, kinematics.euler_xyz_from_R_np(R), q, np.array([s[2] for s in samples]))


def holding_torques(foot: ExudynFoot, q, wrench=None, k_lock: float = 1e6) -> np.ndarray:
    """Joint torques (ankle, subtalar; N m, positive about the joint axes) that Exudyn needs to hold
    the foot at q under its force elements (states relaxed at q), gravity and ``wrench``.

    Found by a static solve with stiff torsional springs locking both joints at q (offset q). The
    returned torques are those the springs apply (the residual holding effort).
    """
    exu, mbs, axes = foot.exu, foot.mbs, foot.model.axes
    q = foot.model.check_pose(q)
    springs = [
        mbs.CreateTorsionalSpringDamper(itemNumbers=[foot.ground, foot.talus], position=list(axes.point_ankle_G),
                                        axis=list(axes.axis_ankle_G), stiffness=k_lock, offset=float(q[0]),
                                        useGlobalFrame=True),
        mbs.CreateTorsionalSpringDamper(itemNumbers=[foot.talus, foot.foot], position=list(axes.point_subtalar_G),
                                        axis=list(axes.axis_subtalar_G), stiffness=k_lock, offset=float(q[1]),
                                        useGlobalFrame=True),
    ]
    if wrench is not None:
        foot.set_wrench(wrench)
    foot.set_static_mode(True)
    mbs.Assemble()
    s = exu.SimulationSettings()
    s.staticSolver.numberOfLoadSteps = 1
    s.staticSolver.verboseMode = 0
    # the residual's floor is ~1e-10 (N, N m: rounding in the 1e6 N m/rad locks); 1e-9 is far below
    # any holding torque of interest (tests compare at 1 %)
    s.staticSolver.newton.relativeTolerance = 1e-12
    s.staticSolver.newton.absoluteTolerance = 1e-9
    s.solution.file.write = False
    s.show.statistics = False
    try:
        mbs.SolveStatic(s)
    except Exception as exc:
        raise SolverError(f"Exudyn static solve at q = {np.rad2deg(q)} deg failed: {exc}") from exc
    rot = exu.OutputVariableType.Rotation
    torques = []
    for spring, off in zip(springs, q):
        angle = float(np.asarray(mbs.GetObjectOutput(spring, rot)).ravel()[-1])
        torques.append(-k_lock * (angle - off))
    # the springs have done their job; make them inert for later use of this system
    for spring in springs:
        mbs.SetObjectParameter(spring, "stiffness", 0.0)
    foot.set_static_mode(False)
    return np.array(torques)


__all__ = ["TALUS_MASS_DEFAULT", "FORCE_PATHS", "casadi_to_esym", "compile_native", "CompiledJointForces", "ElementLaw", "element_laws", "ExudynFoot", "FootRun",
           "simulate_foot", "holding_torques"]
