import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[2] / "README.md"


def test_the_readme_example_runs(tmp_path, monkeypatch):
    """The README's Python example, as printed."""
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(block, str(README), "exec"), scope)
    assert scope["frame"].shape == (420, 360, 3)
    assert (tmp_path / "libs" / "mine.json").exists() and scope["lib"].total_steps > 0
