"""The shared validator of settings."""

import pytest

from pmirl._checks import check_choice


def test_check_choice_accepts_an_allowed_value():
    check_choice("method", "cmaes", ("cmaes", "lbfgs"))


def test_check_choice_names_the_setting_the_holder_and_the_value():
    expected = r"Sampler: init must be one of \('laplace', 'uniform'\), got 'x'"
    with pytest.raises(ValueError, match=expected):
        check_choice("init", "x", ("laplace", "uniform"), where="Sampler")
