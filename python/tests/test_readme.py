"""The quickstarts a reader copies: every Python block of python/README.md and of the repository's README.md,
run as written from the repository root."""

import os
import re

import pytest


def python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("readme", ["python/README.md", "README.md"])
def test_readme_python_blocks_run(root, readme, capsys):
    blocks = python_blocks(root / readme)
    assert blocks, f"{readme} has no Python block"
    cwd = os.getcwd()
    os.chdir(root)
    try:
        for code in blocks:
            exec(compile(code, readme, "exec"), {})
    finally:
        os.chdir(cwd)
