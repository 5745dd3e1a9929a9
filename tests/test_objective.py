import numpy as np
import pytest
from _loops import loop_log_likelihood, loop_q
from _problems import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st

from pmirl.features import Demonstrations, Features
from pmirl.fitting import fit_lbfgs
from pmirl.layout import chunking, segments
from pmirl.model import ModularModel
from pmirl.modules import Module
from pmirl.objective import Objective, reference_log_likelihood


def setup(seed=0, n=20, a=4, estimate_eta=False, eta=1.7):
    rng = np.random.default_rng(seed)
    module_of = np.array([0, 0, 1, 2, 2])
    f = Features(rng.uniform(0, 4, (n, a, 5)), rng.random((n, 5)) > 0.2, module_of, ("t", "o", "p"))
    demos = Demonstrations(f, rng.integers(0, a, n))
    model = ModularModel(
        (Module("t"), Module("o", radius_bounds=(0, 1)), Module("p", objects="sum")),
        estimate_eta=estimate_eta,
        eta=eta,
    )
    return rng, f, demos, model


@pytest.mark.parametrize("seed", range(4))
def test_log_likelihood_matches_loop(seed):
    rng, f, demos, model = setup(seed)
    r, g, rad = rng.uniform(-1, 1, 3), rng.uniform(0.05, 1, 3), np.array([0, 0.4, 0])
    theta = model.pack(r, g, rad)
    q = loop_q(r, g, rad, f.distance, f.present, f.module_of, ("nearest", "nearest", "sum"))
    expected = loop_log_likelihood(q, demos.actions, 1.7)
    assert Objective(model, demos).log_likelihood(theta) == pytest.approx(expected, rel=1e-12)


def test_l1_penalty_eq_2_7():
    rng, _, demos, model = setup(1)
    theta = model.pack([0.5, -0.3, 0.2], [0.9, 0.5, 0.7], [0, 0.2, 0])
    plain, pen = Objective(model, demos), Objective(model, demos, l1=2.0)
    assert pen.penalized(theta) == pytest.approx(plain.log_likelihood(theta) - 2.0 * 1.0)


def test_batch_equals_one_by_one():
    rng, _, demos, model = setup(2, estimate_eta=True)
    obj = Objective(model, demos)
    b = model.bounds
    thetas = rng.uniform(b[:, 0] / 10, b[:, 1] / 10, (16, model.n_parameters))
    thetas[:, [1, 3, 6]] = rng.uniform(0, 1, (16, 3))
    thetas[:, 4] = rng.uniform(0, 1, 16)
    ll, _ = obj.batch(thetas)
    np.testing.assert_allclose(ll, [obj.log_likelihood(t) for t in thetas], rtol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_gradient_matches_finite_differences(seed):
    rng, _, demos, model = setup(seed, estimate_eta=True)
    obj = Objective(model, demos, l1=0.3)
    theta = model.pack(rng.uniform(0.2, 2, 3) * [1, -1, 1], rng.uniform(0.2, 0.95, 3), [0, 0.37, 0])
    _, grad = obj.value_and_grad(theta)
    h = 1e-6
    fd = np.array(
        [
            (obj.penalized(theta + h * e) - obj.penalized(theta - h * e)) / (2 * h)
            for e in np.eye(theta.size)
        ]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6)


def test_hessian_matches_finite_differences_of_gradient():
    rng, _, demos, model = setup(5)
    obj = Objective(model, demos)
    theta = model.pack([0.6, -0.4, 0.3], [0.7, 0.5, 0.8], [0, 0.6, 0])
    hess = obj.hessian(theta)
    h = 1e-5
    fd = np.stack(
        [
            (obj.value_and_grad(theta + h * e)[1] - obj.value_and_grad(theta - h * e)[1]) / (2 * h)
            for e in np.eye(theta.size)
        ]
    )
    np.testing.assert_allclose(hess, fd, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(hess, hess.T, atol=1e-10)


def test_uniform_q_gives_log_uniform_likelihood():
    _, _, demos, model = setup(0)
    theta = model.pack([0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0, 0, 0])
    assert Objective(model, demos).log_likelihood(theta) == pytest.approx(-len(demos) * np.log(4))


def test_errors():
    _, _, demos, model = setup(0)
    with pytest.raises(ValueError, match="L1 weight"):
        Objective(model, demos, l1=-1)
    with pytest.raises(ValueError, match="NaN"):
        Objective(model, demos).log_likelihood(np.full(model.n_parameters, np.nan))
    with pytest.raises(ValueError, match="empty"):
        Objective(model, demos.subset(np.zeros(len(demos), bool)))


def test_weights_and_padding():
    rng, _, demos, model = setup(3)
    theta = model.pack([0.5, -0.3, 0.2], [0.9, 0.5, 0.7], [0, 0.2, 0])
    w = rng.integers(0, 3, len(demos)).astype(float)
    weighted = Objective(model, demos, weights=w).log_likelihood(theta)
    per = [
        Objective(model, demos.subset(np.array([i])), pad_to=1).log_likelihood(theta)
        for i in range(len(demos))
    ]
    assert weighted == pytest.approx(float(np.dot(w, per)), rel=1e-12)
    unpadded = Objective(model, demos, pad_to=len(demos)).log_likelihood(theta)
    assert Objective(model, demos).log_likelihood(theta) == pytest.approx(unpadded, rel=1e-12)
    with pytest.raises(ValueError, match="smaller than"):
        Objective(model, demos, pad_to=3)
    with pytest.raises(ValueError, match="weights must be finite"):
        Objective(model, demos, weights=-np.ones(len(demos)))


@pytest.mark.parametrize("pad_to", [64, 333, 20_000])  # one chunk, odd size, several chunks
def test_padded_objective_equals_unpadded_values_gradients_and_fits(pad_to):
    _, _, demos, model = setup(4, n=40, estimate_eta=True)
    theta = model.pack([0.8, -0.4, 0.3], [0.9, 0.5, 0.7], [0, 0.2, 0])
    plain = Objective(model, demos, l1=0.1, pad_to=len(demos))
    padded = Objective(model, demos, l1=0.1, pad_to=pad_to)
    v0, g0 = plain.value_and_grad(theta)
    v1, g1 = padded.value_and_grad(theta)
    assert v1 == pytest.approx(v0, rel=1e-12)
    np.testing.assert_allclose(g1, g0, rtol=1e-10, atol=1e-12)
    fits = [fit_lbfgs(o, n_starts=2, random_state=3) for o in (plain, padded)]
    assert fits[1].log_likelihood == pytest.approx(fits[0].log_likelihood, abs=1e-4)


def test_values_at_is_log_likelihood_and_penalized():
    rng, _, demos, model = setup(5, estimate_eta=True)
    obj = Objective(model, demos, l1=0.7)
    theta = model.pack(rng.uniform(0.2, 2, 3), rng.uniform(0.2, 0.95, 3), [0, 0.3, 0])
    before = obj.n_evaluations
    ll, pen = obj.values_at(theta)
    assert obj.n_evaluations == before + 1
    assert ll == pytest.approx(obj.log_likelihood(theta), rel=1e-12)
    assert pen == pytest.approx(obj.penalized(theta), rel=1e-12)
    assert pen < ll  # the L1 term is subtracted
    value, grad = obj.value_and_grad(theta)
    assert value == pytest.approx(pen, rel=1e-12) and grad.shape == (model.n_parameters,)


# ----- the specialised objective against the general form -----------------------------------


@settings(max_examples=10, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    objects=st.sampled_from([("nearest",) * 3, ("sum",) * 3, ("nearest", "sum", "sum")]),
    radius=st.booleans(),
    low_discount=st.sampled_from([0.0, 0.1]),
    likelihood=st.sampled_from(["honest", "thesis"]),
    absent=st.floats(0.0, 1.0),
)
def test_specialised_equals_general_property(
    seed, objects, radius, low_discount, likelihood, absent
):
    """Random features, absences (NaN distances), weights and parameters (discounts may be
    exactly 0); the copied layout, float32, and the features read in place."""
    rng = np.random.default_rng(seed)
    n = 40
    demos, model = random_problem(
        rng, n, objects, ("t", "o", "p") if radius else (), low_discount, absent
    )
    b = model.bounds
    theta = rng.uniform(b[:, 0], b[:, 1])
    discount = [j for j, nm in enumerate(model.parameter_names) if nm.endswith("discount")]
    theta[discount[0]] = rng.choice([low_discount, theta[discount[0]]])
    w = rng.integers(0, 3, n).astype(float)
    w[0] = 1.0
    obj = Objective(model, demos, weights=w, likelihood=likelihood)
    expected = reference_log_likelihood(model, theta, demos, w, likelihood)
    assert obj.log_likelihood(theta) == pytest.approx(expected, rel=1e-10, abs=1e-10)
    shared = Objective(model, demos, weights=w, likelihood=likelihood, layout="shared")
    assert shared.log_likelihood(theta) == pytest.approx(expected, rel=1e-10, abs=1e-10)
    gradient = shared.value_and_grad(theta)[1]
    assert np.all(np.isfinite(gradient))
    np.testing.assert_allclose(gradient, obj.value_and_grad(theta)[1], rtol=1e-9, atol=1e-9)
    f32 = Objective(model, demos, weights=w, likelihood=likelihood, dtype="float32")
    assert f32.log_likelihood(theta) == pytest.approx(expected, rel=1e-5, abs=1e-5)


def test_specialisation_drops_unused_terms():
    _, f, _, model = setup(0)
    segs = segments(model, f)
    # nearest, nearest (radius fitted), sum over the two "p" objects
    assert [(s.start, s.stop, s.radius) for s in segs] == [
        (0, 1, False),
        (1, 2, True),
        (2, 4, False),
    ]
    assert all(s.zero_discount for s in segs)
    fixed = ModularModel((Module("t", discount_bounds=(0.1, 0.9)),))
    assert not segments(fixed, f)[0].zero_discount


def test_chunked_layout_equals_one_chunk():
    rng, f, demos, model = setup(4, n=3000, estimate_eta=True)
    theta = model.pack([0.5, -0.3, 0.2], [0.9, 0.5, 0.7], [0, 0.2, 0], eta=4.0)
    chunked = Objective(model, demos, pad_to=40_000)
    assert chunked.data[0].shape[0] > 1
    whole = Objective(model, demos)
    assert chunked.log_likelihood(theta) == pytest.approx(whole.log_likelihood(theta), rel=1e-12)
    np.testing.assert_allclose(
        chunked.value_and_grad(theta)[1], whole.value_and_grad(theta)[1], rtol=1e-10
    )
    values, grads = whole.batch_value_and_grad(np.stack([theta, theta * 0.5]))
    np.testing.assert_allclose(grads[0], whole.value_and_grad(theta)[1], rtol=1e-12)


@pytest.mark.parametrize("size", [64, 16_384, 20_480, 40_000, 1_048_576, 16_385])
def test_chunking_covers_size(size):
    c, b = chunking(size)
    assert c * b >= size and b <= 16_384 and (c == 1 or b >= 1024)


def test_thesis_convention_gradient_finite_at_zero_and_tiny_rewards():
    _, _, demos, model = setup(0)
    obj = Objective(model, demos, likelihood="thesis")
    for scale in (0.0, 1e-200):
        theta = model.pack(np.full(3, scale), [0.5, 0.5, 0.5], [0, 0.3, 0])
        value, grad = obj.value_and_grad(theta)
        assert np.isfinite(value) and np.all(np.isfinite(grad))
    assert obj.log_likelihood(model.pack(np.zeros(3), [0.5] * 3)) == pytest.approx(
        -len(demos) * np.log(4)
    )
