"""The integrand's hand-built reverse derivative (muscle equilibrium by the implicit function
theorem) against casadi's reverse mode through the unrolled Newton solve, on the full model."""
import casadi as ca
import numpy as np
import pytest

from optimize import spline_problem as SP


@pytest.fixture(scope="module")
def functions(model):
    f = SP.integrand_function(model)
    return f, f.reverse(1), SP.integrand_reverse_ift(model, f)


def test_signature_is_that_of_casadi_reverse(functions):
    f, ref, ift = functions
    assert ift.name() == ref.name() == "adj1_" + f.name()
    assert ift.name_in() == ref.name_in() and ift.name_out() == ref.name_out()
    for i in range(ref.n_in()):
        assert ift.sparsity_in(i) == ref.sparsity_in(i)
    for i in range(ref.n_out()):
        assert ift.sparsity_out(i) == ref.sparsity_out(i)


def test_ift_gradient_equals_reverse_mode_through_the_solver(model, functions):
    _, ref, ift = functions
    rng = np.random.default_rng(7)
    w = rng.uniform(0.1, 1.0, ref.size1_in(1))
    lo, hi = model.q_lower, model.q_upper
    for k in range(12):
        q = lo + (hi - lo) * rng.uniform(0.05, 0.95, 2)
        # nominal parameters, then perturbed ones (rest lengths, muscle data, attachment points)
        p = model.p_nominal if k < 6 else model.p_nominal * (1 + 0.05 * rng.standard_normal(model.p_nominal.size))
        seed = rng.uniform(0.5, 2.0)
        for a, b in zip(ift(q, w, p, 0, seed), ref(q, w, p, 0, seed)):
            a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
            assert np.all(np.isfinite(a))
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * max(1.0, np.max(np.abs(b))))


def test_some_muscles_are_taut_so_the_test_means_something(model):
    # at end range several passive MTUs carry force: the IFT branch is exercised above
    f_mus = np.asarray(model.f_static(np.radians([-35.0, -25.0]), model.p_nominal)[1]).ravel()
    assert np.count_nonzero(f_mus > 1.0) >= 2


@pytest.fixture(scope="module")
def small_model():
    """The real model data reduced to the Table 6.3 ligaments and three muscles (a few seconds to
    compile at -O0), so the compiled paths run in the suite."""
    from biomech.model import build_model, load_model_constants
    from geometry.anatomy import load_default_anatomy
    from geometry.attachments import load_attachments

    att = load_attachments()
    keep = {"ATaFL", "CFL", "LTaCL", "PTaFL", "SOL", "TIBANT", "PERLONG"}
    for name in att.names:
        if name not in keep:
            att = att.remove_element(name)
    return build_model(load_default_anatomy(), att, load_model_constants())


def test_fused_cost_and_gradient_solve_is_the_plain_solve(small_model, tmp_path):
    """The compiled problem's fused (cost, gradient) callback solve takes the same iterates as the
    plain expression NLP: same iterations, same optimum; its gradient is the casadi gradient."""
    plain = SP.SplinePathProblem(small_model)
    fast = SP.SplinePathProblem(small_model, compiled=True, cache_dir=tmp_path)
    assert fast.compiled and fast.f_cost_and_gradient is not None
    end = (np.radians(30.0), np.radians(15.0))
    a, b = plain.solve(end=end), fast.solve(end=end)
    assert a.success and b.success and b.iterations == a.iterations
    assert b.cost_final == pytest.approx(a.cost_final, rel=1e-10)
    np.testing.assert_allclose(b.keypoints, a.keypoints, rtol=0, atol=1e-8)
    par = plain.parameters((0.0, 0.0), end, SP.TABLE_6_3_WEIGHTS)
    grad_plain = plain.solver.get_function("nlp_grad_f")
    for P in (a.keypoints_initial, a.keypoints):
        z = plain.decision_from_keypoints(P)
        c, g = fast.f_cost_and_gradient(z, par)
        f_ref, g_ref = grad_plain(z, par)
        assert float(c) == pytest.approx(float(f_ref), rel=1e-12)
        np.testing.assert_allclose(np.asarray(g).ravel(), np.asarray(g_ref).ravel(), rtol=1e-9, atol=1e-12)
    # a second solve with other parameters does not reuse the first one's cached values
    p2 = small_model.p_nominal * 1.02
    a2, b2 = plain.solve(end=end, p=p2), fast.solve(end=end, p=p2)
    assert b2.cost_final == pytest.approx(a2.cost_final, rel=1e-10) and b2.cost_final != pytest.approx(b.cost_final)


def test_a_compiled_integrand_on_disk_is_loaded_without_building_it(small_model, tmp_path, monkeypatch):
    """build_missing=False solves symbolically while nothing is compiled (and compiles nothing);
    once compiled, a new problem loads both integrands from the cache by the model's data hash,
    without building their symbolic expressions, and finds the same optimum."""
    end = (np.radians(30.0), np.radians(15.0))
    plain = SP.SplinePathProblem(small_model, compiled=True, cache_dir=tmp_path, build_missing=False)
    assert not plain.compiled and plain.f_cost_and_gradient is None
    assert not list(tmp_path.glob("*.so"))
    SP.SplinePathProblem(small_model, compiled=True, cache_dir=tmp_path)  # compiles both
    assert len(list(tmp_path.glob("path_cost_*.so"))) == 2

    def refuse(*args, **kwargs):
        raise AssertionError("a cache hit must not build the integrand's expressions")

    nlp_model = SP.smoothed_model(small_model, SP.SplineSettings().ligament_smoothing)
    build_point = SP.integrand_function

    def point_integrand(model):  # the exact law's (for the reports) is still built; the NLP's is not
        if model is nlp_model:
            refuse()
        return build_point(model)

    monkeypatch.setattr(SP, "integrand_value_and_gradient", refuse)
    monkeypatch.setattr(SP, "_integrand_source", refuse)
    monkeypatch.setattr(SP, "integrand_function", point_integrand)
    fast = SP.SplinePathProblem(small_model, compiled=True, cache_dir=tmp_path, build_missing=False)
    assert fast.compiled and fast.f_cost_and_gradient is not None
    a, b = plain.solve(end=end), fast.solve(end=end)
    assert a.success and b.success and b.iterations == a.iterations
    assert b.cost_final == pytest.approx(a.cost_final, rel=1e-10)
