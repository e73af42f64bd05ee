"""What the CLI and the result objects show a user: short reprs, units on plots and in
table headers, progress on stderr, where outputs go by default."""

import pytest

import crane3d
from crane3d.transfer import TransferComparison


@pytest.fixture(scope="module")
def zv():
    crane = crane3d.Crane()
    return crane3d.baseline_transfer(crane, (0, 0), (0.5, 0.2), 4.0, 20, 30.0, shaper="zv")


def test_transfer_result_repr_is_short_and_names_the_units(zv):
    text = repr(zv)
    assert len(text) < 400, len(text)
    assert "ZV shaped" in text and "N = 20" in text and "T = 4 s" in text
    assert "m," in text and "deg" in text
    assert "array" not in text and "\n" not in text


def test_transfer_comparison_repr_is_short(zv):
    cmp = TransferComparison(results={"ZV shaped": zv, "again": zv})
    text = repr(cmp)
    assert len(text) < 200, text
    assert "2 transfers" in text and "'ZV shaped'" in text and "'again'" in text
