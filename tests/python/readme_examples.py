"""Runs every ```python block of README.md, in order, in one namespace. Used by
test_readme.py and by .ci/wheel.sh in each wheel's fresh venv."""

import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def blocks() -> list:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def main() -> int:
    code = blocks()
    if not code:
        print("README.md has no python examples", file=sys.stderr)
        return 1
    namespace = {"__name__": "__readme__"}
    for i, block in enumerate(code):
        exec(compile(block, f"README.md python block {i + 1}", "exec"), namespace)
    print(f"ran {len(code)} README example block(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
