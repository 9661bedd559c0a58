"""The bridge to the original 2017 env: course pairing (no OpenSim needed), then, where the
`opensim` extra is installed, the port against the recorded 2017 rollouts, the observation
adapter and the transfer report."""

import json
import pathlib

import numpy as np
import pytest

import musclepat
from musclepat import _core

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_a_runner_runs_a_given_course_and_reports_it():
    r = _core.Runner(json.dumps({"difficulty": 2, "max_obstacles": 10}))
    muscles = [1.0] * 18
    muscles[11] = 0.85  # the 2017 env weakens glut_max_l as its "left psoas"
    course = {"obstacles": [[2.5, 0.01, 0.08], [1.2, -0.02, 0.1]], "muscles": muscles}
    r.set_course(json.dumps(course))
    for seed in (0, 1):
        obs = r.reset(seed)
        got = json.loads(r.course_json())
        assert got["obstacles"] == [[1.2, -0.02, 0.1], [2.5, 0.01, 0.08]]
        assert got["muscles"][11] == 0.85
        assert obs[38] == pytest.approx(1.2 - obs[1], abs=1e-6)
    with pytest.raises(ValueError, match=r"course.obstacles\[0\]"):
        r.set_course(json.dumps({"obstacles": [[1, 0, 0]], "muscles": [1.0] * 18}))
    with pytest.raises(ValueError, match="course"):
        r.set_course(json.dumps({"obstacles": [], "muscles": [1.0] * 17}))
    r.set_course(None)
    r.reset(0)
    assert len(json.loads(r.course_json())["obstacles"]) == 10


def test_the_feature_observer_is_the_runners_own_frame_stack():
    cfg = {"features": True, "history": 1, "history_lag": 2}
    fo = _core.FeatureObserver(json.dumps(cfg))
    values = {"pelvis": [0.0, 0.0, 0.9, 0.0, 2.0, 0.0], "psoas": [1.0, 1.0]}
    first = fo.observe(json.dumps(values), [])
    assert first.shape == (98,)
    assert first[3] == pytest.approx(1.0)  # pelvis_vx / 2
    np.testing.assert_array_equal(first[:49], first[49:])  # the start repeats the first frame
    values["pelvis"][4] = 4.0
    fo.observe(json.dumps(values), [])
    third = fo.observe(json.dumps(values), [])
    assert third[3] == pytest.approx(2.0) and third[49 + 3] == pytest.approx(1.0)  # two steps back
    with pytest.raises(ValueError, match="frame values"):
        fo.observe(json.dumps({"pelvs": [0] * 6}), [])


def test_a_ddpg_agent_opens_in_python():
    p = _core.Agent(str(ROOT / "agents/quick/seed_4"))
    cfg = json.loads(p.config_json())
    n = _core.Runner(json.dumps(cfg["runner"])).observation_size
    a = p.act(np.zeros(n, dtype=np.float32))
    assert a.shape == (18,) and cfg["ddpg"]["action_repeat"] >= 1 and p.learner == "ddpg"
    with pytest.raises(ValueError, match=f"the agent takes {n}"):
        p.act(np.zeros(n + 1, dtype=np.float32))
    with pytest.raises(ValueError, match="no best weights"):
        _core.Agent(str(ROOT / "agents/quick-seed0"), True)


osim = pytest.importorskip("opensim", reason="the opensim extra is not installed (pip install './python[opensim]')")


def test_the_port_reproduces_the_2017_env_rollouts():
    from musclepat.opensim import RunEnv

    ref = json.loads((ROOT / "assets/opensim/zeros_200.json").read_text())
    env = RunEnv(max_obstacles=3)
    obs = env.reset(difficulty=0, seed=0)
    np.testing.assert_allclose(obs, ref["obs0"], atol=1e-9)
    for k in range(30):
        obs, _, done, _ = env.step([0.0] * 18)
        np.testing.assert_allclose(obs, ref["steps"][k]["obs"], atol=1e-7)
        assert not done


def test_the_2017_course_draw_and_its_quirks():
    from musclepat.opensim import RunEnv

    env = RunEnv(max_obstacles=10)
    env.reset(difficulty=2, seed=3)
    d = env.env_desc
    assert len(d["obstacles"]) == 10 and d["obstacles"] == sorted(d["obstacles"])
    assert d["muscles"][11] != 1.0 and d["muscles"][12] == 1.0  # "left psoas" is glut_max_l
    again = RunEnv(max_obstacles=10)
    again.reset(difficulty=2, seed=3)
    assert again.env_desc == d


def test_the_adapter_matches_the_runners_frames_on_shared_states():
    from musclepat.opensim.adapter import check

    rng = np.random.default_rng(0)
    actions = (rng.random((40, 18)) > 0.5).astype(float).tolist()
    worst = check(actions, steps=40)
    assert len(worst) == 49
    assert max(d for d, _ in worst.values()) < 0.02, sorted(worst.items(), key=lambda kv: -kv[1][0])[:3]


def test_the_transfer_report_pairs_courses(tmp_path):
    from musclepat.opensim import evaluate

    res = evaluate(str(ROOT / "agents/sprint/seed_0"), best=True, episodes=1, conditions="round2")
    for key in ("mean_distance", "falls", "stalled", "episodes", "musclepat_mean_distance", "musclepat_falls", "distance_ci95", "musclepat_release_rebounds"):
        assert key in res
    ep = res["per_episode"][0]
    step, seconds = ep["opensim"]["slowest_step"]
    assert 0 <= step < ep["opensim"]["steps"] and seconds > 0
    # The sprinter trained per sphere: its own physics has no release to rebound.
    assert ep["musclepat"]["release_rebounds"] == 0
    assert len(ep["env_desc"]["obstacles"]) == 10
    assert ep["opensim"]["steps"] >= 1 and res["episodes"] == 1
    with pytest.raises(ValueError, match="conditions"):
        evaluate(str(ROOT / "agents/sprint/seed_0"), conditions="round3")


def test_a_stalled_opensim_step_ends_its_episode_flagged():
    from musclepat.opensim import RunEnv
    from musclepat.opensim.transfer import Agent, opensim_episode

    agent = Agent(str(ROOT / "agents/sprint/seed_0"), best=True)
    o = opensim_episode(agent, RunEnv(max_obstacles=10), 2, 0, step_seconds=1e-9)
    assert (o["steps"], o["stalled"]) == (1, True) and o["seconds"] > 0
    o = opensim_episode(agent, RunEnv(max_obstacles=10), 2, 0, max_steps=3)
    assert (o["steps"], o["stalled"]) == (3, False)


def test_record_writes_a_rollout_env_compare_reads(tmp_path, cli):
    from musclepat.opensim.record import record_file

    seq = tmp_path / "seq.csv"
    seq.write_text("\n".join(",".join(["1"] * 9 + ["0"] * 9) for _ in range(20)))
    out = tmp_path / "out"
    out.mkdir()
    done = record_file((str(seq), str(out), 20, False))
    assert done["steps"] == 20
    text = cli("env", "compare", out)
    assert "divergence" in text and "seq" in text
    bad = tmp_path / "bad.csv"
    bad.write_text("0.5,0.5\n")
    with pytest.raises(ValueError, match="bad.csv: line 1: 2 numbers"):
        record_file((str(bad), str(out), 20, False))
