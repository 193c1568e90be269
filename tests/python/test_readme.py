"""The README's Python example runs as written."""

import pathlib
import shutil

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_the_readme_python_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    start = text.index("```python", text.index("## Python")) + len("```python")
    code = text[start : text.index("```", start)]
    shutil.copytree(ROOT / "sweeps", tmp_path / "sweeps")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "runs" / "pick_place_nominal.mcap").exists()
