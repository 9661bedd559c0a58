"""Does an agent trained in musclepat run in the 2017 env? Closed-loop episodes of an agent in
OpenSim (``RunEnv``) beside the same agent in musclepat on the paired course."""

import json
import math
import time

import numpy as np

from .. import _core
from ..agent import load_agent
from ..env import QUIRKS_2017
from .adapter import Observer
from .runenv import RunEnv

CONDITIONS = {"round1": (2, 3), "round2": (2, 10)}


class Agent:
    """A musclepat agent folder as the bridge runs it (any learner, through the door): its
    greedy action as float64, the runner settings it was trained on, and its action repeat."""

    def __init__(self, path, best=False):
        self.path, self.best = path, best
        self.trained = load_agent(path, best)
        self.kind = self.trained.variant
        self.action_repeat = self.trained.action_repeat
        self.runner = self.trained.runner

    def act(self, obs):
        return np.asarray(self.trained.act(obs), dtype=np.float64)


STEP_SECONDS = 60.0  # a 10 ms OpenSim step takes 0.03-0.3 s; minutes means the integrator stalls
EPISODE_SECONDS = 1800.0


def opensim_episode(agent, env, difficulty, seed, env_desc=None, max_steps=1000, step_seconds=STEP_SECONDS, episode_seconds=EPISODE_SECONDS):
    """One closed-loop episode in OpenSim: distance (pelvis x travelled), steps, fall, the
    course, and the excitations of every control step. A step longer than ``step_seconds`` or
    an episode longer than ``episode_seconds`` of wall clock ends the episode there with
    ``stalled`` set (OpenSim's integrator can take minutes over one step; the distance is the
    one reached)."""
    observer = Observer(agent.runner.get("observation"))
    env.reset(difficulty=difficulty, seed=seed, env_desc=env_desc)
    observer.reset()
    obs = observer.observe(env)
    x0 = env.current_state[1]
    actions, steps, done, action, stalled = [], 0, False, None, False
    slowest = [0, 0.0]
    start = time.monotonic()
    while not done and steps < max_steps:
        if steps % agent.action_repeat == 0:
            action = agent.act(obs)
        t = time.monotonic()
        _, _, done, info = env.step(action)
        actions.append([float(a) for a in action])
        steps += 1
        obs = observer.observe(env)
        now = time.monotonic()
        if now - t > slowest[1]:
            slowest = [steps - 1, now - t]
        if "error" in info:
            break
        if not done and (now - t > step_seconds or now - start > episode_seconds):
            stalled = True
            break
    fell = env.current_state[2] < 0.65
    return {
        "distance": env.current_state[1] - x0,
        "steps": steps,
        "fell": bool(fell),
        "stalled": stalled,
        "seconds": time.monotonic() - start,
        "slowest_step": slowest,
        "env_desc": env.env_desc,
        "actions": actions,
    }


def musclepat_episode(agent, env_desc, difficulty, max_obstacles, seed):
    """The same agent in musclepat on the course ``env_desc`` (obstacles and strengths as the
    2017 env drew them), on its own physics with the 2017 env's quirks, which OpenSim has."""
    cfg = dict(agent.runner, difficulty=difficulty, max_obstacles=max_obstacles, **QUIRKS_2017)
    runner = _core.Runner(json.dumps(cfg))
    runner.set_course(json.dumps({"obstacles": env_desc["obstacles"], "muscles": env_desc["muscles"]}))
    obs = runner.reset(seed)
    steps, info, done, action = 0, {"distance": 0.0, "fell": False}, False, None
    while not done:
        if steps % agent.action_repeat == 0:
            action = agent.act(obs).astype(np.float32)
        obs, _, terminated, truncated, info = runner.step(action)
        steps += 1
        done = terminated or truncated
    return {
        "distance": info["distance"],
        "steps": steps,
        "fell": bool(info["fell"]),
        "release_rebounds": runner.release_rebounds,
    }


def _episode(job):
    path, best, difficulty, max_obstacles, seed, step_seconds, episode_seconds = job
    agent = Agent(path, best)
    env = RunEnv(max_obstacles=max_obstacles)
    o = opensim_episode(agent, env, difficulty, seed, step_seconds=step_seconds, episode_seconds=episode_seconds)
    m = musclepat_episode(agent, o["env_desc"], difficulty, max_obstacles, seed)
    kept = ("distance", "steps", "fell", "stalled", "seconds", "slowest_step")
    return {"seed": seed, "opensim": {k: o[k] for k in kept}, "musclepat": m, "env_desc": o["env_desc"]}


def bootstrap_ci(xs, n=2000, seed=0):
    """95% bootstrap interval of the mean."""
    xs = np.asarray(xs, dtype=float)
    if len(xs) < 2:
        return [float(xs.mean()), float(xs.mean())] if len(xs) else [math.nan, math.nan]
    rng = np.random.default_rng(seed)
    means = rng.choice(xs, size=(n, len(xs))).mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def evaluate(
    path,
    best=False,
    episodes=10,
    conditions=None,
    first_seed=0,
    jobs=1,
    progress=None,
    step_seconds=STEP_SECONDS,
    episode_seconds=EPISODE_SECONDS,
):
    """Closed-loop episodes of the agent at ``path`` in OpenSim (course seeds ``first_seed`` on,
    drawn by the 2017 code), each paired with the same course in musclepat; ``progress`` is
    called with each episode's result as it ends. An OpenSim episode that stalls (a step over
    ``step_seconds``, the episode over ``episode_seconds``) ends there and is counted in
    ``stalled``."""
    agent = Agent(path, best)
    if conditions is None:
        difficulty, max_obstacles = int(agent.runner.get("difficulty", 0)), int(agent.runner.get("max_obstacles", 3))
    elif conditions in CONDITIONS:
        difficulty, max_obstacles = CONDITIONS[conditions]
    else:
        raise ValueError(f"conditions: {conditions!r}, expected one of {sorted(CONDITIONS)}")
    jobs_list = [(path, best, difficulty, max_obstacles, first_seed + i, step_seconds, episode_seconds) for i in range(episodes)]
    results = []
    if jobs > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(jobs) as pool:
            for r in pool.imap_unordered(_episode, jobs_list, chunksize=1):
                results.append(r)
                if progress:
                    progress(r)
        results.sort(key=lambda r: r["seed"])
    else:
        for j in jobs_list:
            results.append(_episode(j))
            if progress:
                progress(results[-1])
    od = [r["opensim"]["distance"] for r in results]
    md = [r["musclepat"]["distance"] for r in results]
    return {
        "agent": path,
        "best": best,
        "kind": agent.kind,
        "conditions": conditions,
        "difficulty": difficulty,
        "max_obstacles": max_obstacles,
        "action_repeat": agent.action_repeat,
        "episodes": len(results),
        "mean_distance": float(np.mean(od)),
        "distance_ci95": bootstrap_ci(od),
        "falls": sum(r["opensim"]["fell"] for r in results),
        "stalled": sum(r["opensim"]["stalled"] for r in results),
        "mean_steps": float(np.mean([r["opensim"]["steps"] for r in results])),
        "musclepat_mean_distance": float(np.mean(md)),
        "musclepat_distance_ci95": bootstrap_ci(md),
        "musclepat_falls": sum(r["musclepat"]["fell"] for r in results),
        "musclepat_release_rebounds": float(np.mean([r["musclepat"]["release_rebounds"] for r in results])),
        "per_episode": results,
    }
