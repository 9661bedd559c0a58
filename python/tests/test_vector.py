import gymnasium as gym
import numpy as np
import pytest

import musclepat


def test_make_vec_and_spaces():
    envs = gym.make_vec("musclepat/Runner-v0", num_envs=3, vectorization_mode="vector_entry_point", difficulty=1)
    assert isinstance(envs, gym.vector.VectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 41) and obs.dtype == np.float32
    assert envs.action_space.shape == (3, 18)
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert rew.shape == (3,) and term.dtype == bool and info["distance"].shape == (3,)
    envs.close()


@pytest.mark.parametrize("threads", [1, 2])
def test_each_env_steps_as_a_single_env_would(threads):
    """Bit for bit, through autoresets (NEXT_STEP), whatever the thread count."""
    n, steps = 5, 250
    rng = np.random.default_rng(1)
    actions = rng.random((steps, n, 18), dtype=np.float32)
    envs = musclepat.RunnerVectorEnv(n, difficulty=2, threads=threads)
    assert envs.threads == min(threads, n)
    obs, _ = envs.reset(seed=10)
    got_obs, got_rew, got_done = [obs], [], []
    for a in actions:
        obs, rew, term, trunc, _ = envs.step(a)
        got_obs.append(obs)
        got_rew.append(rew)
        got_done.append(term | trunc)
    resets = 0
    for i in range(n):
        env = musclepat.RunnerEnv(difficulty=2)
        o, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(got_obs[0][i], o)
        ended = False
        for t, a in enumerate(actions[:, i]):
            if ended:  # the vector env's next step is the reset
                o, _ = env.reset()
                r, d = 0.0, False
                resets += 1
            else:
                o, r, term, trunc, _ = env.step(a)
                d = term or trunc
            ended = d
            np.testing.assert_array_equal(got_obs[t + 1][i], o)
            assert got_rew[t][i] == r and got_done[t][i] == d
    assert resets > 0  # random excitations fall within 250 steps: the autoreset path ran


def test_vector_errors_name_the_input():
    envs = musclepat.RunnerVectorEnv(2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \[2, 17\]"):
        envs.step(np.zeros((2, 17), np.float32))
    bad = np.zeros((2, 18), np.float32)
    bad[1, 3] = np.inf
    with pytest.raises(ValueError, match="env 1"):
        envs.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        musclepat.RunnerVectorEnv(0)
