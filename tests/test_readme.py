"""The README's Python blocks run as written, in a fresh folder (issue 9 item 13b: the block
passed a 4-vector θ to a 2-D QuadraticSet and used names it never defined)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", README.read_text(encoding="utf-8"),
                      flags=re.MULTILINE | re.DOTALL)


def test_the_readme_has_python_blocks():
    assert python_blocks()


@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_readme_python_block_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the block writes set.npz into the working folder
    namespace: dict = {"__name__": "__readme__"}
    exec(compile(python_blocks()[index], f"README.md python block {index}", "exec"), namespace)
    if index == 0:  # what the first block's comments claim
        assert not namespace["S"].contains(namespace["theta"])
        assert namespace["sol"].ok and namespace["S2"].contains(namespace["sol"].theta)
        assert namespace["best"].ok and namespace["Q"].contains(namespace["best"].theta)
        assert (tmp_path / "set.npz").is_file()
