import json

import numpy as np
import pytest

import musclepat


def binary_actions(n, seed):
    return (np.random.default_rng(seed).random((n, 18)) < 0.3).astype(np.float32)


def test_harvest_actions_counts_every_row():
    a = binary_actions(500, 0)
    lib = musclepat.harvest_actions(a)
    assert lib.total_steps == 500
    patterns = {"".join("1" if x else "0" for x in row) for row in a > 0.5}
    assert len(lib) == len(patterns)
    top, count = lib.counts()[0]
    assert count == sum(1 for row in a > 0.5 if "".join("1" if x else "0" for x in row) == top)
    assert lib.count(top) == count
    assert lib.excitations(3).shape == (3, 18)
    assert lib.ranked("folded")[0]["id"] == 1
    with pytest.raises(ValueError, match="view"):
        lib.counts("diagonal")


def test_merge_adds_up_and_commutes():
    a = musclepat.harvest_actions(binary_actions(300, 1), source="a")
    b = musclepat.harvest_actions(binary_actions(200, 2), source="b")
    ab, ba = a.merge(b), b.merge(a)
    assert ab == ba and ab.total_steps == 500
    assert ab.sources == ["a", "b"]
    with pytest.raises(ValueError, match="source"):
        a.merge(a)


def test_round_trip_with_the_cli(cli, tmp_path):
    """Python's file is what the CLI reads, and the CLI's harvest is what Python counts."""
    a = binary_actions(400, 3)
    csv = tmp_path / "actions.csv"
    np.savetxt(csv, a, delimiter=",", fmt="%g")
    py = musclepat.harvest_actions(np.loadtxt(csv, delimiter=",", dtype=np.float32))
    py_path = tmp_path / "py.json"
    py.save(str(py_path))
    assert json.loads(cli("patterns", "stats", py_path, "--json"))["unique"] == py.stats()["unique"]
    cli_path = tmp_path / "cli.json"
    cli("harvest", "--from-actions", csv, "--out", cli_path)
    from_cli = musclepat.PatternLibrary.load(str(cli_path))
    assert from_cli.counts() == py.counts()
    assert from_cli.stats() == py.stats()
    assert musclepat.PatternLibrary.from_json(from_cli.to_json()) == from_cli


def test_bad_library_file_names_file_and_field(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "musclepat-pattern-library", "version": 99}')
    with pytest.raises(ValueError, match=r"bad\.json.*version"):
        musclepat.PatternLibrary.load(str(path))


def test_harvest_policy_counts_each_step_of_each_episode():
    calls = []

    def policy(obs):
        calls.append(obs)
        return np.where(np.arange(18) % 2 == 0, 1.0, 0.0)  # one pattern, held

    lib = musclepat.harvest_policy(policy, env=musclepat.RunnerEnv(), episodes=2, source="alternate")
    assert lib.total_steps == len(calls) and len(lib) == 1
    assert lib.counts()[0] == ("10" * 9, len(calls))
    assert lib.stats()["saturation"] == 1.0


def test_harvest_policy_takes_an_sb3_model_like_object():
    class Model:
        def predict(self, obs, deterministic=False):
            assert deterministic
            return np.full(18, 2.0), None  # out of bounds: clipped as the env clips

    lib = musclepat.harvest_policy(Model(), episodes=1)
    assert lib.counts()[0][0] == "1" * 18
