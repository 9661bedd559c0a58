"""Any shipped agent in Python, through the Rust door: `load_agent`, SB3's `predict`, the env it
was trained on."""
import json
import pathlib

import numpy as np
import pytest

import musclepat

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_a_shipped_sprinter_runs_its_eval_episode_in_three_lines():
    report = json.loads((ROOT / "agents/sprint/seed_0/eval.json").read_text())
    assert (report["agent"], report["conditions"]) == ("ppo", "round2")  # final weights, 2017 final
    agent = musclepat.load_agent(ROOT / "agents/sprint/seed_0")
    env = agent.make_env(conditions="round2")
    obs, info = env.reset(seed=musclepat.EVAL_SEED_BASE)  # `eval`'s first episode
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.predict(obs)[0])
        done = terminated or truncated
    assert info["distance"] == pytest.approx(report["episode_scores"][0], abs=1e-9)
    assert (agent.learner, agent.action_repeat, env.action_repeat) == ("ppo", 4, 4)


@pytest.mark.parametrize(
    "folder, learner, critic",
    [("agents/quick/seed_4", "ddpg", True), ("agents/dqn-paper/seed_0", "dqn", True), ("agents/ppo-bernoulli/seed_0", "ppo", False)],
)
def test_every_learner_opens_and_acts(folder, learner, critic):
    agent = musclepat.load_agent(ROOT / folder)
    env = agent.make_env()
    obs, _ = env.reset(seed=0)
    a = agent(obs)
    assert a.shape == (18,) and agent.learner == learner and agent._core.has_critic == critic
    np.testing.assert_array_equal(agent.predict(obs, deterministic=True)[0], a)
    assert obs.shape == (agent.observation_size,)


def test_harvest_policy_takes_a_loaded_agent():
    agent = musclepat.load_agent(ROOT / "agents/quick/seed_4")
    lib = musclepat.harvest_policy(agent, env=agent.make_env(), episodes=1)
    assert len(lib) > 10 and lib.total_steps > 100


def test_a_missing_or_bad_folder_is_named(tmp_path):
    with pytest.raises(ValueError, match="no config.toml"):
        musclepat.load_agent(tmp_path)
    (tmp_path / "config.toml").write_text('learner = "a2c"\n')
    with pytest.raises(ValueError, match='learner = "a2c": must be one of ddpg, dqn, ppo, sac'):
        musclepat.load_agent(tmp_path)
    with pytest.raises(ValueError, match="conditions"):
        musclepat.load_agent(ROOT / "agents/quick/seed_4").make_env(conditions="round3")


def test_gym_make_takes_the_2017_conditions_and_an_action_repeat():
    import gymnasium as gym

    env = gym.make("musclepat/Runner-v0", conditions="round2", action_repeat=4)
    assert env.spec.max_episode_steps == musclepat.MAX_STEPS
    core = env.unwrapped
    assert (core.difficulty, core.config()["max_obstacles"], core.action_repeat) == (2, 10, 4)
    # The 2017 code's quirks come with its conditions, as `--conditions round2` sets them.
    assert (core.config()["left_psoas"], core.config()["obstacle_radius"]) == ("glut_max_l", "osim2017")
    obs, _ = env.reset(seed=0)
    steps = 0
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(18, dtype=np.float32))
        steps += 1
        done = terminated or truncated
    assert info["fell"] and steps < musclepat.MAX_STEPS // 4  # limp muscles fall within 2.5 s
    with pytest.raises(ValueError, match="conditions"):
        musclepat.RunnerEnv(conditions="round3")
    with pytest.raises(ValueError, match="action_repeat"):
        musclepat.RunnerEnv(action_repeat=0)


def test_make_vec_env_builds_the_agents_env_n_times():
    agent = musclepat.load_agent(ROOT / "agents/sprint/seed_0")
    envs = agent.make_vec_env(2, conditions="round2")
    obs, _ = envs.reset(seed=musclepat.EVAL_SEED_BASE)
    assert obs.shape == (2, agent.observation_size)
    actions, _ = agent.predict(obs)
    assert actions.shape == (2, 18)
    np.testing.assert_array_equal(actions[0], agent(obs[0]))
    obs, rewards, terminated, truncated, info = envs.step(actions)
    assert rewards.shape == (2,) and obs.shape == (2, agent.observation_size)
    envs.close()
    with pytest.raises(ValueError, match="n: 0"):
        agent.make_vec_env(0)
