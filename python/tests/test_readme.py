import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[2]
README = ROOT / "README.md"


def test_the_readme_example_runs(monkeypatch):
    """The README's Python example, as printed, from the repository's root: a shipped sprinter
    in the env it was trained on, for one decision."""
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    monkeypatch.chdir(ROOT)
    scope = {}
    exec(compile(block, str(README), "exec"), scope)
    agent, obs = scope["agent"], scope["obs"]
    assert obs.shape == (agent.observation_size,) and agent.learner == "ppo"
    assert scope["info"]["distance"] != 0.0 and not scope["terminated"]
