"""The shared validator of settings."""

import pytest

from pmirl._checks import check_choice, check_master_seed


def test_check_choice_accepts_an_allowed_value():
    check_choice("method", "cmaes", ("cmaes", "lbfgs"))


def test_check_choice_names_the_setting_the_holder_and_the_value():
    expected = r"Sampler: init must be one of \('laplace', 'uniform'\), got 'x'"
    with pytest.raises(ValueError, match=expected):
        check_choice("init", "x", ("laplace", "uniform"), where="Sampler")


def test_check_master_seed_refuses_a_different_nested_seed():

    check_master_seed("loo.seed", 0, 0, 7)  # left at its default: taken from the master
    check_master_seed("loo.seed", 7, 0, 7)  # the same as the master
    with pytest.raises(ValueError, match="Config: loo.seed = 5 differs from the master seed 7"):
        check_master_seed("loo.seed", 5, 0, 7, "Config")
