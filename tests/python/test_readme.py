"""The README's Python examples run as written."""

import readme_examples


def test_readme_examples_run(capsys):
    assert readme_examples.blocks()
    assert readme_examples.main() == 0
    assert "ran" in capsys.readouterr().out
