import csv

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import musclepat


def random_actions(n, seed=0):
    return np.random.default_rng(seed).random((n, musclepat.N_MUSCLES), dtype=np.float32)


def rollout(env, seed, actions, options=None):
    obs, _ = env.reset(seed=seed, options=options)
    out = [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        out.append(obs)
        if terminated or truncated:
            break
    return np.stack(out)


@pytest.mark.filterwarnings("ignore:.*Box observation space")
@pytest.mark.parametrize("kwargs", [{}, {"observation": "features", "history": 2}, {"difficulty": 2}])
def test_gymnasium_check_env_passes(kwargs):
    env = gym.make("musclepat/Runner-v0", render_mode="rgb_array", **kwargs)
    check_env(env.unwrapped)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_sb3_check_env_passes():
    checker = pytest.importorskip("stable_baselines3.common.env_checker")
    checker.check_env(musclepat.RunnerEnv(difficulty=1), warn=True)


def test_spaces_and_names():
    env = musclepat.RunnerEnv()
    assert env.observation_space.shape == (41,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (18,)
    assert (env.action_space.low == 0).all() and (env.action_space.high == 1).all()
    assert len(env.observation_names) == 41 and len(env.action_names) == 18
    features = musclepat.RunnerEnv(observation="features", history=1)
    assert features.observation_space.shape[0] == 2 * musclepat.RunnerEnv(observation="features").observation_space.shape[0]


def test_same_seed_same_trajectory_and_other_seed_other_obstacles():
    actions = random_actions(300)
    a = rollout(musclepat.RunnerEnv(difficulty=2), 7, actions)
    b = rollout(musclepat.RunnerEnv(difficulty=2), 7, actions)
    c = rollout(musclepat.RunnerEnv(difficulty=2), 8, actions)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[: len(c)], c[: len(a)])


def test_matches_the_cli_rollout_exactly(cli, tmp_path):
    obs_csv, act_csv = tmp_path / "obs.csv", tmp_path / "actions.csv"
    cli("env", "rollout", "--env", "runner", "--difficulty", 1, "--seed", 5, "--steps", 150, "--out", obs_csv, "--actions-out", act_csv)
    with open(obs_csv) as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    n_obs = len(header) - 4
    expected = np.array([[np.float32(x) for x in r[1 : 1 + n_obs]] for r in rows], dtype=np.float32)
    actions = np.loadtxt(act_csv, delimiter=",", dtype=np.float32, ndmin=2)
    got = rollout(musclepat.RunnerEnv(), 5, actions, options={"difficulty": 1})
    assert got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)


def test_episode_end_info_and_step_after_end_is_an_error():
    env = musclepat.RunnerEnv()
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.zeros(18, np.float32))
        steps += 1
        done = terminated or truncated
    assert terminated and info["fell"] and not info["blew_up"]
    assert set(info) == {"distance", "fell", "blew_up", "shaping", "release_rebounds"}
    assert 0 < steps < musclepat.MAX_STEPS
    with pytest.raises(ValueError, match="after the episode ended"):
        env.step(np.zeros(18, np.float32))


def test_bad_input_is_a_clear_error():
    env = musclepat.RunnerEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="17 entries, expected 18"):
        env.step(np.zeros(17, np.float32))
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.full(18, np.nan, np.float32))
    with pytest.raises(ValueError, match="difficuly"):
        musclepat.RunnerEnv(config={"difficuly": 1})
    with pytest.raises(ValueError, match="observation"):
        musclepat.RunnerEnv(observation="pixels")
    with pytest.raises(ValueError, match="unknown"):
        env.reset(options={"speed": 2})


def test_difficulty_option_changes_the_obstacles():
    env = musclepat.RunnerEnv()
    flat, _ = env.reset(seed=3)
    assert env.config()["difficulty"] == 0
    hilly, _ = env.reset(seed=3, options={"difficulty": 1})
    assert env.difficulty == 1 and env.config()["difficulty"] == 1
    assert not np.array_equal(flat, hilly)  # the 2017 observation lists the next obstacle


def test_rgb_array_frames():
    env = gym.make("musclepat/Runner-v0", render_mode="rgb_array", difficulty=1)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (420, 360, 3) and first.dtype == np.uint8
    assert (first < 128).any() and (first == 255).any()  # a dark figure on white
    for a in random_actions(30):
        env.step(a)
    assert not np.array_equal(first, env.render())
    assert musclepat.RunnerEnv(render_mode=None).render() is None


def test_record_video_writes_a_file(tmp_path):
    pytest.importorskip("moviepy")
    videos = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(gym.make("musclepat/Runner-v0", render_mode="rgb_array"), str(videos))
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(18, np.float32))
        done = terminated or truncated
    env.close()
    assert list(videos.glob("*.mp4"))


def test_reset_noise_scale_perturbs_the_start_by_seed():
    # Gymnasium's MuJoCo walkers' reset_noise_scale, through the runner config.
    plain = musclepat.RunnerEnv()
    noisy = musclepat.RunnerEnv(config={"reset_noise_scale": 0.005})
    start = plain.reset(seed=1)[0]
    assert np.array_equal(start, plain.reset(seed=2)[0])
    a, b = noisy.reset(seed=1)[0], noisy.reset(seed=2)[0]
    assert not np.array_equal(a, b)
    assert np.array_equal(a, noisy.reset(seed=1)[0])
    # The 2017 observation's first entry is the pelvis tilt.
    assert 0 < abs(a[0] - start[0]) <= 0.005 + 1e-6
    with pytest.raises(ValueError, match="reset_noise_scale"):
        musclepat.RunnerEnv(config={"reset_noise_scale": -0.1})


def test_velocity_match_shaping_is_reported_apart_and_checked():
    # osim-rl 2018's speed-matching term: standing still at the start costs
    # velocity_match * velocity_target**2 per second, cancelling the alive bonus here.
    env = musclepat.RunnerEnv(config={"shaping": {"alive": 1.0, "velocity_match": 0.25}})
    alive = musclepat.RunnerEnv(config={"shaping": {"alive": 1.0}})
    env.reset(seed=0)
    alive.reset(seed=0)
    action = np.zeros(18, dtype=np.float32)
    _, reward, _, _, info = env.step(action)
    _, alive_reward, _, _, alive_info = alive.step(action)
    assert reward == alive_reward
    assert abs(alive_info["shaping"] - 0.01) < 1e-9  # 1 per second, 0.01 s
    assert abs(info["shaping"]) < 0.005
    with pytest.raises(ValueError, match="velocity_match"):
        musclepat.RunnerEnv(config={"shaping": {"velocity_match": -1.0}})


def test_release_rebounds_are_reported_and_charged_by_the_shaping():
    import json
    from pathlib import Path

    rollout = json.loads((Path(__file__).parents[2] / "assets/opensim-agents/sprint_seed_2-best.json").read_text())
    actions = np.asarray(rollout["actions"], dtype=np.float32)

    def run(config):
        env = musclepat.RunnerEnv(config=dict(substeps=8, **config))
        env.reset(seed=0)
        shaping, info = 0.0, {}
        for a in actions:
            _, _, terminated, truncated, info = env.step(a)
            shaping += info["shaping"]
            if terminated or truncated:
                break
        return info["release_rebounds"], shaping

    rebounds, _ = run({"foot_release": "simbody"})
    charged, shaping = run({"foot_release": "simbody", "shaping": {"release_rebound": 0.5}})
    assert rebounds > 0 and charged == rebounds
    assert abs(shaping + 0.5 * rebounds) < 1e-9
    assert run({"foot_release": "per_sphere"})[0] == 0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"difficulty": 3}, "runner.difficulty = 3"),
        ({"difficulty": 7}, "runner.difficulty = 7"),
        ({"config": {"substeps": 0}}, "runner.substeps = 0"),
        ({"config": {"observation": {"history": 500}}}, "runner.observation.history = 500"),
    ],
)
def test_out_of_range_settings_raise_value_error_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        musclepat.RunnerEnv(**kwargs)
