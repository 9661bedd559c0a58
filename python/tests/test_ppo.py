"""PPO from Python: train a short CartPole run into a folder, load it, act with it."""
import numpy as np

import musclepat


def test_train_then_load_a_ppo_agent(tmp_path):
    out = tmp_path / "ppo"
    sets = ["total_steps=2048", "checkpoint_every=1024", "eval_every=1024", "eval_episodes=1"]
    res = musclepat.train_ppo(str(out), preset="ppo-cartpole", seeds=[0], sets=sets)
    assert res[0]["steps"] == 2048 and res[0]["updates"] == 8
    for best in (False, True):
        policy = musclepat.load_agent(out / "seed_0", best=best)
        a = policy.act(np.zeros(4, dtype=np.float32))
        assert a.shape == (1,) and a[0] in (0.0, 1.0) and policy.learner == "ppo"
        assert policy.config()["env"] == "cartpole" and policy.config()["learner"] == "ppo"


def test_a_bad_setting_is_named(tmp_path):
    try:
        musclepat.train_ppo(str(tmp_path / "x"), preset="ppo-cartpole", sets=["ppo.num_minibatches=0"])
    except ValueError as e:
        assert "ppo.num_minibatches" in str(e)
    else:
        raise AssertionError("a bad setting trained")
