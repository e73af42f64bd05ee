"""The names and forms replaced by one word per concept still work, and say so once used:
the run-log names of crane3d.identify before "run log", and measurement noise as a
(position, angle) pair instead of the dict every noise argument takes."""

import sys
import warnings

import numpy as np
import pytest

import crane3d

RENAMED = {
    "Measurements": "RunLog",
    "MeasurementError": "RunLogError",
    "load_measurements": "load_run_log",
    "simulate_measurements": "simulate_run_log",
}


@pytest.mark.parametrize("old, new", RENAMED.items())
def test_an_old_name_is_the_new_object_and_warns_at_the_caller(old, new):
    identify_module = sys.modules["crane3d.identify"]
    for module in (crane3d, identify_module):
        with pytest.warns(DeprecationWarning, match=f"crane3d.{old} is deprecated") as w:
            got = getattr(module, old)
        assert got is getattr(crane3d, new)
        assert w[0].filename == __file__  # the warning points at this line, not at crane3d
    with pytest.warns(DeprecationWarning):
        exec(f"from crane3d import {old}", {})  # the import form works too
    assert old not in crane3d.__all__ and new in crane3d.__all__


def test_a_name_that_never_was_is_still_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'Measurement'"):
        crane3d.Measurement  # noqa: B018


def test_the_new_names_do_not_warn(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        t = np.linspace(0.0, 1.0, 11)
        log = crane3d.simulate_run_log(crane3d.Crane(), t, np.zeros((11, 2)))
        assert isinstance(log, crane3d.RunLog)
        log.to_csv(tmp_path / "log.csv")
        assert len(crane3d.load_run_log(tmp_path / "log.csv")) == 11
        with pytest.raises(crane3d.RunLogError):
            crane3d.load_run_log(tmp_path / "missing.csv")


def _loop(noise):
    return crane3d.simulate_closed_loop(
        crane3d.Crane(), np.zeros(8), lambda t, y: np.zeros(2), 0.01, 0.2,
        measurement_noise=noise, seed=5,
    )  # fmt: skip


def test_noise_as_a_pair_warns_and_equals_the_dict():
    with pytest.warns(DeprecationWarning, match=r"\{'pos': 0.001, 'angle': 0.002\}") as w:
        pair = _loop((1e-3, 2e-3))
    assert w[0].filename == __file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(_loop({"pos": 1e-3, "angle": 2e-3}).y, pair.y)


def test_the_environment_warns_at_its_caller_too():
    envs = pytest.importorskip("crane3d.envs")
    with pytest.warns(DeprecationWarning, match="as a pair is deprecated") as w:
        envs.CraneTransferEnv(measurement_noise=(1e-3, 2e-3))
    assert w[0].filename == __file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        envs.CraneTransferEnv(measurement_noise={"pos": 1e-3, "angle": 2e-3})


def test_a_bad_pair_is_refused_as_before():
    # the checks come first: a pair that cannot be used is an error, not a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="measurement_noise"):
            _loop((-1e-3, 0.0))
