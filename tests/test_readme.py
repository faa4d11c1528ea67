"""The README's Python example runs as written (the API a script uses is the one it shows)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1, "the README shows one Python example"
    exec(compile(blocks[0], str(README), "exec"), {})
    assert "iterations; rendered vs predicted" in capsys.readouterr().out
