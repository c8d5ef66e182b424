"""The package docstrings' examples run and print what they show; the documented method lists are complete."""

import doctest
import inspect

import puma_env
import puma_env.model.load
import tuners
from puma_env.reproduction.tuning import tune


def test_the_package_docstrings_examples_print_what_they_show():
    for module, least in ((puma_env, 4), (tuners, 4), (puma_env.model.load, 2)):
        failed, attempted = doctest.testmod(module, verbose=False, report=True)
        assert attempted >= least, f"{module.__name__}: {attempted} examples"
        assert failed == 0, f"{module.__name__}: {failed} of {attempted} examples failed"


def test_tunes_docstring_names_every_method():
    doc = inspect.getdoc(tune)
    missing = [name for name in tuners.METHODS if name not in doc]
    assert not missing


def test_the_environments_starting_state_covers_the_hardware_preset():
    doc = inspect.getdoc(puma_env.Puma560TrackEnv)
    start = doc.split("## Starting state", 1)[1].split("##", 1)[0]
    assert "hardware" in start.lower() and "first pose" in start
