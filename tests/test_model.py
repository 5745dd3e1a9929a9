import numpy as np
import pytest
from _loops import loop_q
from hypothesis import given, settings
from hypothesis import strategies as st

from pmirl.features import Demonstrations, Features
from pmirl.model import ModularModel
from pmirl.modules import Module


def random_features(seed, n=12, a=5, per_module=(3, 2, 4)):
    rng = np.random.default_rng(seed)
    module_of = np.repeat(np.arange(len(per_module)), per_module)
    k = module_of.size
    distance = rng.uniform(0.0, 6.0, (n, a, k))
    present = rng.random((n, k)) > 0.3
    return Features(distance, present, module_of, ("target", "obstacle", "path"))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("objects", [("nearest",) * 3, ("sum",) * 3, ("nearest", "sum", "nearest")])
def test_q_matches_loop(seed, objects):
    f = random_features(seed)
    rng = np.random.default_rng(100 + seed)
    modules = tuple(
        Module(name, radius_bounds=(0.0, 2.0), objects=o)
        for name, o in zip(f.module_names, objects, strict=True)
    )
    model = ModularModel(modules)
    rewards = rng.uniform(-1, 1, 3)
    discounts = rng.uniform(0, 1, 3)
    radii = rng.uniform(0, 2, 3)
    theta = model.pack(rewards, discounts, radii)
    expected = loop_q(rewards, discounts, radii, f.distance, f.present, f.module_of, objects)
    np.testing.assert_allclose(model.q_values(theta, f), expected, rtol=1e-12, atol=1e-12)


def test_single_object_closed_form():
    # one object, distances 0..4 after the actions: Q = r * gamma ** max(0, d - radius)
    d = np.arange(5.0).reshape(1, 5, 1)
    f = Features(d, np.ones((1, 1), bool), np.zeros(1, int), ("target",))
    model = ModularModel((Module("target", radius_bounds=(0, 3)),))
    q = model.q_values(model.pack([2.0], [0.5], [1.0]), f)
    np.testing.assert_allclose(q[0], 2.0 * 0.5 ** np.array([0, 0, 1, 2, 3]))


def test_discount_zero_and_one():
    d = np.array([[[0.0], [1.0], [2.5]]])
    f = Features(d, np.ones((1, 1), bool), np.zeros(1, int), ("m",))
    model = ModularModel((Module("m"),))
    np.testing.assert_allclose(model.q_values(model.pack([1.0], [0.0]), f)[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(model.q_values(model.pack([1.0], [1.0]), f)[0], [1.0, 1.0, 1.0])


def test_absent_objects_contribute_nothing():
    f = random_features(0)
    absent = Features(f.distance, np.zeros_like(f.present), f.module_of, f.module_names)
    model = ModularModel(tuple(Module(n) for n in f.module_names))
    theta = model.pack([1, -1, 1], [0.9, 0.5, 0.7])
    np.testing.assert_array_equal(model.q_values(theta, absent), 0.0)


def test_policy_is_softmax_with_eta():
    f = random_features(1)
    model = ModularModel(tuple(Module(n) for n in f.module_names), eta=3.0)
    theta = model.pack([1, -1, 0.5], [0.9, 0.5, 0.7])
    q = model.q_values(theta, f)
    p = model.policy(theta, f)
    expected = np.exp(3.0 * q) / np.exp(3.0 * q).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(p, expected, rtol=1e-12)


def test_estimated_eta_normalisation_keeps_policy():
    f = random_features(2)
    modules = tuple(Module(n) for n in f.module_names)
    est = ModularModel(modules, estimate_eta=True)
    theta = est.pack([0.5, -0.25, 0.25], [0.9, 0.5, 0.7], eta=8.0)
    norm = est.normalize(theta)
    np.testing.assert_allclose(np.abs(norm["normalized_rewards"]).sum(), 1.0)
    assert norm["eta"] == pytest.approx(8.0)
    fixed = ModularModel(modules, eta=norm["eta"])
    theta_fixed = fixed.pack(norm["normalized_rewards"], norm["discounts"])
    np.testing.assert_allclose(est.policy(theta, f), fixed.policy(theta_fixed, f), rtol=1e-10)


def test_parameter_names_bounds_and_fixed():
    model = ModularModel(
        (Module("a", radius_bounds=(0, 2)), Module("b", fixed_discount=0.9)),
        estimate_eta=True,
        eta_max=10.0,
    )
    assert model.parameter_names == ("a.reward", "a.discount", "a.radius", "b.reward")
    np.testing.assert_array_equal(model.bounds, [[-10, 10], [0, 1], [0, 2], [-10, 10]])
    _, discounts, _, _ = model.unpack(np.array([1.0, 0.3, 0.5, 2.0]))
    np.testing.assert_allclose(discounts, [0.3, 0.9])


def test_bad_input_errors():
    f = random_features(0)
    with pytest.raises(ValueError, match="unknown module name"):
        ModularModel((Module("nope"),)).q_values([1.0, 0.5], f)
    with pytest.raises(ValueError, match="discount"):
        Module("a", discount_bounds=(0.0, 1.5))
    with pytest.raises(ValueError, match="discount"):
        Module("a", fixed_discount=-0.1)
    with pytest.raises(ValueError, match="discounts must lie"):
        ModularModel((Module("a"),)).pack([1.0], [1.2])
    with pytest.raises(ValueError, match="theta must have 2 entries"):
        ModularModel((Module("target"),)).q_values([1.0, 0.5, 0.3], f)
    with pytest.raises(ValueError, match="objects must be one of"):
        Module("a", objects="all")
    with pytest.raises(ValueError, match="unique"):
        ModularModel((Module("a"), Module("a")))


@settings(max_examples=40, deadline=None)
@given(
    data=st.data(),
    n=st.integers(1, 4),
    a=st.integers(1, 4),
    per_module=st.lists(st.integers(0, 3), min_size=1, max_size=3),
    objects=st.sampled_from(["nearest", "sum"]),
)
def test_q_matches_loop_property(data, n, a, per_module, objects):
    """Any shapes, absent objects, discounts at 0 and 1, radii beyond the distances."""
    module_of = np.repeat(np.arange(len(per_module)), per_module)
    k = module_of.size
    floats = st.floats(0.0, 10.0, allow_nan=False)
    distance = np.array(data.draw(st.lists(floats, min_size=n * a * k, max_size=n * a * k)))
    present = np.array(data.draw(st.lists(st.booleans(), min_size=n * k, max_size=n * k)))
    m = len(per_module)
    rewards = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=m, max_size=m)))
    discounts = np.array(
        data.draw(st.lists(st.sampled_from([0.0, 0.3, 0.9, 1.0]), min_size=m, max_size=m))
    )
    radii = np.array(data.draw(st.lists(st.floats(0, 3), min_size=m, max_size=m)))
    names = tuple(f"m{i}" for i in range(m))
    f = Features(distance.reshape(n, a, k), present.reshape(n, k), module_of, names)
    model = ModularModel(tuple(Module(nm, radius_bounds=(0, 3), objects=objects) for nm in names))
    q = model.q_values(model.pack(rewards, discounts, radii), f)
    expected = loop_q(rewards, discounts, radii, f.distance, f.present, module_of, (objects,) * m)
    np.testing.assert_allclose(q, expected, rtol=1e-12, atol=1e-300)


def test_discount_zero_just_off_the_object_is_zero_with_finite_gradient():
    from pmirl.objective import Objective

    d = np.array([[[0.0], [1e-5], [0.3]]])
    f = Features(d, np.ones((1, 1), bool), np.zeros(1, int), ("m",))
    model = ModularModel((Module("m"),))
    theta = model.pack([1.0], [0.0])
    np.testing.assert_array_equal(model.q_values(theta, f)[0], [1.0, 0.0, 0.0])
    _, grad = Objective(model, Demonstrations(f, np.array([0]))).value_and_grad(theta)
    assert np.all(np.isfinite(grad))


def test_unpack_numpy_theta_gives_numpy_arrays_equal_to_the_jax_path():
    import jax.numpy as jnp

    model = ModularModel(
        (
            Module("a", radius_bounds=(0.0, 2.0)),
            Module("b", fixed_discount=0.5),
            Module("c", fixed_reward=0.25),
        ),
        estimate_eta=True,
    )
    theta = np.random.default_rng(3).uniform(0.1, 0.9, model.n_parameters)
    numpy_out = model.unpack(theta)
    jax_out = model.unpack(jnp.asarray(theta))
    for a, b in zip(numpy_out[:3], jax_out[:3], strict=True):
        assert isinstance(a, np.ndarray) and a.dtype == np.float64
        np.testing.assert_array_equal(a, np.asarray(b))
    assert numpy_out[3] == jax_out[3]
    assert numpy_out[1][1] == 0.5 and numpy_out[0][2] == 0.25  # fixed values kept
    model.unpack(theta)  # no state shared between calls
    np.testing.assert_array_equal(model.unpack(theta)[0], numpy_out[0])


def test_unit_cube_maps_onto_the_bounds_with_span_one_where_they_coincide():
    model = ModularModel(
        (Module("a", discount_bounds=(0.2, 0.8)), Module("b", discount_bounds=(0.5, 0.5))),
        estimate_eta=True,
        eta_max=10.0,
    )
    lo, span = model.unit_cube
    np.testing.assert_array_equal(lo, model.bounds[:, 0])
    np.testing.assert_array_equal(lo + span, np.where(span == 1.0, lo + 1.0, model.bounds[:, 1]))
    b = list(model.parameter_names).index("b.discount")
    assert span[b] == 1.0 and lo[b] == 0.5
    assert span[list(model.parameter_names).index("a.discount")] == pytest.approx(0.6)


def _unpack_one_by_one(model: ModularModel, theta: np.ndarray):
    """The reference: each free parameter written into its module's slot, one at a time."""
    values = dict(zip(("reward", "discount", "radius"), model._base_arrays(), strict=True))
    index = {m.name: i for i, m in enumerate(model.modules)}
    for name, value in zip(model.parameter_names, theta, strict=False):
        module, kind = name.split(".")
        values[kind][index[module]] = value
    return list(values.values())


def test_unpack_equals_writing_the_parameters_one_at_a_time_on_random_thetas():
    import jax
    import jax.numpy as jnp

    model = ModularModel(
        (
            Module("a", radius_bounds=(0.0, 2.0)),
            Module("b", fixed_discount=0.5, radius_bounds=(0.1, 1.0)),
            Module("c", fixed_reward=0.25),
            Module("d", fixed_reward=-1.0, fixed_discount=0.9),
        )
    )
    rng = np.random.default_rng(11)
    unpack = jax.jit(lambda t: model.unpack(t)[:3])
    for _ in range(20):
        lo, hi = model.bounds.T
        theta = rng.uniform(lo, hi)
        expected = _unpack_one_by_one(model, theta)
        for got in (model.unpack(theta)[:3], model.unpack(jnp.asarray(theta))[:3], unpack(theta)):
            for a, b in zip(got, expected, strict=True):
                np.testing.assert_array_equal(np.asarray(a), b)
