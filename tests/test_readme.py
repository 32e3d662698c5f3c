"""The README's quickstart runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def test_quickstart_runs(capsys) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    assert blocks, "the README has a Python quickstart"
    namespace: dict[str, object] = {}
    exec(compile(blocks[0], str(README), "exec"), namespace)
    result = namespace["result"]
    assert result.q.shape == (16,)  # type: ignore[attr-defined]
    assert "converged" in capsys.readouterr().out
    assert len(blocks) == 2, "the README's second example (calibration and the pipeline)"
    namespace = {}
    exec(compile(blocks[1], str(README), "exec"), namespace)  # each snippet runs on its own
    assert namespace["result"].constrained == frozenset({"index"})  # type: ignore[attr-defined]
    assert namespace["command"].q.shape == (16,)  # type: ignore[attr-defined]


def test_the_two_commands_are_stated() -> None:
    text = README.read_text()
    assert "make demo" in text and "make test" in text
