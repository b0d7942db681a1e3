"""The README's port-contract example (a user P–P controller and wall) runs."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_bring_your_own_blocks_example_runs(capsys):
    (code,) = re.findall(
        r"```python ports\n(.*?)```", README.read_text(encoding="utf-8"), re.DOTALL
    )
    exec(compile(code, str(README), "exec"), {})  # noqa: S102 -- runs our own README
    status, touched = capsys.readouterr().out.split()
    assert status == "completed" and touched == "True"
