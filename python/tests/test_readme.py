"""The quickstarts a reader copies: the Python blocks of python/README.md and of the repository's README.md, run
in order as one session per file (a later block may use an earlier one's imports), from an empty directory
outside the repository (they need nothing but the installed package). A block that uses tag_rs.sb3 needs
Stable-Baselines3 (required in CI: TAG_RS_REQUIRE_SB3=1)."""

import importlib.util
import os
import re

import pytest


def python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("readme", ["python/README.md", "README.md"])
def test_readme_python_blocks_run(root, readme, tmp_path):
    blocks = python_blocks(root / readme)
    assert blocks, f"{readme} has no Python block"
    have_sb3 = importlib.util.find_spec("stable_baselines3") is not None or os.environ.get("TAG_RS_REQUIRE_SB3")
    session = {}
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        for code in blocks:
            if "tag_rs.sb3" in code and not have_sb3:
                continue
            exec(compile(code, readme, "exec"), session)
    finally:
        os.chdir(cwd)
