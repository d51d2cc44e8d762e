"""docs/walkthrough.md runs as written (its python blocks, in order, in a fresh directory)."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "walkthrough.md"


def test_walkthrough_runs_as_written(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) >= 6
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for k, code in enumerate(blocks):
        exec(compile(code, f"{DOC.name}[block {k}]", "exec"), namespace)
    assert (tmp_path / "report" / "report.html").exists()
