"""The objective's ``layout="shared"``: the features read in place, equal to the copied layout.

The property test against the general form is in test_objective.py."""

import numpy as np
import pytest
from _problems import random_problem

from pmirl import layout as layout_module
from pmirl._arrays import ALIGNMENT, aligned
from pmirl._jax import jax
from pmirl.arbitration import Rule
from pmirl.features import ALIGNED_MIN_BYTES
from pmirl.fitting import fit_lbfgs
from pmirl.layout import CHUNK, SHARED_MEMORY_SHARE, SHARED_MIN_BYTES, choose, unshareable
from pmirl.model import ModularModel
from pmirl.objective import Objective


def problem(seed, n, radius=True, low_discount=0.0, per_module=(1, 3, 2)):
    """:func:`random_problem` with a random theta within the bounds and weights 0 to 2."""
    rng = np.random.default_rng(seed)
    demos, model = random_problem(
        rng, n, radius=("o",) if radius else (), low_discount=low_discount, per_module=per_module
    )
    b = model.bounds
    theta = rng.uniform(b[:, 0], b[:, 1])
    return demos, model, theta, rng.integers(0, 3, n).astype(float) + (np.arange(n) == 0)


def test_shared_equals_copy_over_several_chunks_and_a_remainder():
    n = 2 * CHUNK + 333
    demos, model, theta, w = problem(1, n)
    shared = Objective(model, demos, weights=w, l1=0.2, layout="shared")
    assert shared.spec.columns == ((0,), None, (4, 5))  # "o": nearest of 3, reduced once
    copy = Objective(model, demos, weights=w, l1=0.2, layout="copy")
    assert shared.log_likelihood(theta) == pytest.approx(copy.log_likelihood(theta), rel=1e-12)
    assert shared.penalized(theta) == pytest.approx(copy.penalized(theta), rel=1e-12)
    v0, g0 = copy.value_and_grad(theta)
    v1, g1 = shared.value_and_grad(theta)
    assert v1 == pytest.approx(v0, rel=1e-12)
    assert np.all(np.isfinite(g1))  # NaN distances of absent objects stay out of the gradient
    np.testing.assert_allclose(g1, g0, rtol=1e-9)
    thetas = np.stack([theta, np.clip(theta * 0.7, model.bounds[:, 0], model.bounds[:, 1])])
    for a, b in zip(shared.batch(thetas), copy.batch(thetas), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12)
    for a, b in zip(
        shared.batch_value_and_grad(thetas), copy.batch_value_and_grad(thetas), strict=True
    ):
        np.testing.assert_allclose(a, b, rtol=1e-9)
    np.testing.assert_allclose(shared.hessian(theta), copy.hessian(theta), rtol=1e-7, atol=1e-6)


def test_shared_fit_equals_copied_fit():
    demos, model, _, w = problem(2, 3000, radius=False, low_discount=0.05)  # a smooth optimum
    fits = [
        fit_lbfgs(Objective(model, demos, weights=w, layout=lay), n_starts=2, random_state=0)
        for lay in ("copy", "shared")
    ]
    assert fits[1].log_likelihood == pytest.approx(fits[0].log_likelihood, abs=1e-4)
    np.testing.assert_allclose(fits[1].params, fits[0].params, atol=1e-3)


def test_shared_layout_holds_no_copy_of_the_features():
    demos, model, theta, _ = problem(3, 20_000, per_module=(1, 1, 1))
    distance = demos.features.distance
    assert distance.nbytes >= ALIGNED_MIN_BYTES and distance.ctypes.data % ALIGNMENT == 0
    shared = Objective(model, demos, layout="shared")
    if jax.default_backend() == "cpu":
        assert shared.data[0][0].unsafe_buffer_pointer() == distance.ctypes.data
    copy = Objective(model, demos, layout="copy")
    assert copy.data[0].unsafe_buffer_pointer() != distance.ctypes.data


def test_aligned_copies_only_what_is_misaligned_or_strided():
    buffer = np.zeros(10_000 + 8)
    for offset in range(8):
        view = buffer[offset : offset + 10_000]
        out = aligned(view)
        assert out.ctypes.data % ALIGNMENT == 0 and np.array_equal(out, view)
        assert (out is view) == (view.ctypes.data % ALIGNMENT == 0)
    strided = aligned(np.arange(40.0).reshape(4, 10)[:, ::2])
    assert strided.flags.c_contiguous and strided.ctypes.data % ALIGNMENT == 0
    assert np.array_equal(strided, np.arange(40.0).reshape(4, 10)[:, ::2])
    assert aligned(np.zeros((0, 3))).shape == (0, 3)


def test_choose_layout(monkeypatch):
    gib = 1 << 30
    monkeypatch.setattr(layout_module, "available_memory", lambda: gib)
    assert choose("copy", None, 10 * gib) == "copy"
    assert choose("shared", None, 1) == "shared"
    assert choose("auto", None, int(SHARED_MEMORY_SHARE * gib) - 1) == "copy"
    big = int(SHARED_MEMORY_SHARE * gib) + 1
    assert choose("auto", None, big) == ("shared" if jax.default_backend() == "cpu" else "copy")
    assert choose("auto", "padding", big) == "copy"
    monkeypatch.setattr(layout_module, "available_memory", lambda: SHARED_MIN_BYTES)
    assert choose("auto", None, SHARED_MIN_BYTES - 1) == "copy"  # small copies: never shared
    monkeypatch.setattr(layout_module, "available_memory", lambda: None)
    assert choose("auto", None, big) == "copy"  # unknown memory: the fast layout
    with pytest.raises(ValueError, match="layout must be one of"):
        choose("inplace", None, 1)
    with pytest.raises(ValueError, match="not possible here: padding"):
        choose("shared", "padding", 1)


def test_auto_shares_the_features_when_memory_is_short(monkeypatch):
    demos, model, theta, _ = problem(5, 2000)
    monkeypatch.setattr(layout_module, "SHARED_MIN_BYTES", 0)
    monkeypatch.setattr(layout_module, "available_memory", lambda: 1 << 20)
    short = Objective(model, demos)
    assert short.layout == ("shared" if jax.default_backend() == "cpu" else "copy")
    monkeypatch.setattr(layout_module, "available_memory", lambda: 1 << 40)
    plenty = Objective(model, demos)
    assert plenty.layout == "copy"
    assert short.log_likelihood(theta) == pytest.approx(plenty.log_likelihood(theta), rel=1e-12)


def test_what_cannot_be_shared_is_an_error_naming_why():
    demos, model, _, _ = problem(4, 50)
    assert unshareable(model, 50, 50, "float64") is None
    with pytest.raises(ValueError, match="float32"):
        Objective(model, demos, dtype="float32", layout="shared")
    with pytest.raises(ValueError, match="padding 50 decisions to 64"):
        Objective(model, demos, pad_to=64, layout="shared")
    ruled = ModularModel(model.modules, rule=Rule("schedule"))
    with pytest.raises(ValueError, match="combination rule"):
        Objective(ruled, demos, layout="shared")
    assert Objective(model, demos, layout="shared").n_decisions == 50  # no padding needed


def test_subset_of_large_features_is_aligned_and_equal():
    demos, *_ = problem(6, 30_000, per_module=(1, 1, 1))
    f = demos.features
    rng = np.random.default_rng(0)
    for index in (
        rng.random(f.n_decisions) < 0.8,
        rng.permutation(f.n_decisions)[:25_000],
        slice(100, 29_000, 1),
        np.array([-1, 0, 5]),
    ):
        part = f.subset(index)
        np.testing.assert_array_equal(part.distance, f.distance[index])
        np.testing.assert_array_equal(part.present, f.present[index])
        if part.distance.nbytes >= ALIGNED_MIN_BYTES:
            assert part.distance.ctypes.data % ALIGNMENT == 0
    for bad, error in (
        (np.ones(5, bool), "boolean index needs shape"),
        (np.array([f.n_decisions]), "out of range"),
        (np.array([-f.n_decisions - 1]), "out of range"),
        (np.array([0.5]), "boolean mask or integers"),
    ):
        with pytest.raises(IndexError, match=error):
            f.subset(bad)
