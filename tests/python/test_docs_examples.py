"""The Python examples of the documentation pages run as written; their asserts check the
figures the page quotes. On the pages of SELF_CONTAINED each block runs on its own, in a
fresh namespace, as a reader who copies one would run it; on the others a page's blocks
run in order, in one namespace."""

import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGES = ["control-design.md", "robust.md", "closed-loop.md"]
SELF_CONTAINED = {"closed-loop.md"}


def blocks(page: str) -> list:
    return re.findall(r"```python\n(.*?)```", (DOCS / page).read_text(), flags=re.S)


@pytest.mark.parametrize("page", PAGES)
def test_docs_examples_run(page, capsys):
    code = blocks(page)
    assert code, f"docs/{page} has no python examples"
    # as a script runs them: blocks guarded by `if __name__ == "__main__":` run too
    namespace = {"__name__": "__main__"}
    for i, block in enumerate(code):
        if page in SELF_CONTAINED:
            namespace = {"__name__": "__docs__"}
        exec(compile(block, f"docs/{page} python block {i + 1}", "exec"), namespace)
