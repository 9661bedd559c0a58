"""Open-loop rollouts in the 2017 env, written as the reference files that ``musclepat env
compare DIR`` replays (the format of ``assets/opensim/README.md``)."""

import csv
import json
import os

import opensim

from .runenv import RunEnv


def read_actions(path):
    """Rows of 18 excitations (``harvest --actions-out``'s CSV), naming the file and line."""
    rows = []
    with open(path) as f:
        for i, row in enumerate(csv.reader(f), 1):
            if not row:
                continue
            try:
                vals = [float(x) for x in row]
            except ValueError:
                raise ValueError(f"{path}: line {i}: not numbers") from None
            if len(vals) != 18:
                raise ValueError(f"{path}: line {i}: {len(vals)} numbers, expected 18 excitations")
            rows.append(vals)
    if not rows:
        raise ValueError(f"{path}: no rows")
    return rows


def internals(env):
    """Each muscle's activation, fibre length (m) and tendon force (N), and each foot's
    Hunt-Crossley force on the floor (N; x, y): where the two simulators part."""
    s, m = env.state, env.model
    m.realizeDynamics(s)
    mus = [env.muscleSet.get(i) for i in range(18)]
    feet = []
    for name in ("foot_r", "foot_l"):
        f = env.forceSet.get(name)
        rec = f.getRecordValues(s)
        feet.append([rec.get(0), rec.get(1)])
    return {
        "activation": [round(x.getActivation(s), 6) for x in mus],
        "fibre_length": [round(x.getFiberLength(s), 7) for x in mus],
        "tendon_force": [round(x.getTendonForce(s), 3) for x in mus],
        "contact_force": [[round(v, 3) for v in f] for f in feet],
    }


def record(actions, name, description="", steps=300, after_fall=11, with_internals=False, max_obstacles=3):
    """Replay ``actions`` from the 2017 start at difficulty 0 for at most ``steps`` steps,
    stopping ``after_fall`` steps after the first fall (post-fall data mean nothing physically
    and cost OpenSim the most; 11 so that a fall within 10 steps of it can be seen)."""
    env = RunEnv(max_obstacles=max_obstacles)
    obs0 = env.reset(difficulty=0, seed=0)
    out_steps, fall = [], None
    rnd = lambda o: [round(v, 7) for v in o]
    for k, a in enumerate(actions[:steps]):
        obs, reward, done, info = env.step(a)
        step = {"t": round((k + 1) * env.stepsize, 6), "obs": rnd(obs), "reward": reward, "done": bool(done)}
        if with_internals:
            step["internals"] = internals(env)
        out_steps.append(step)
        if "error" in info:
            break
        if fall is None and obs[2] < 0.65:
            fall = k + 1
        if fall is not None and k + 1 >= fall + after_fall:
            break
    return {
        "name": name,
        "description": description,
        "difficulty": 0,
        "seed": 0,
        "actions": [[round(x, 6) for x in a] for a in actions[: len(out_steps)]],
        "obs0": rnd(obs0),
        "steps": out_steps,
        "steps_completed": len(out_steps),
        "fall_step": fall,
        "integrator_error": None,
        "env_desc": env.env_desc,
        "muscle_max_isometric_force_N": env.maxforces,
        "opensim_version": opensim.GetVersion(),
    }


def record_file(job):
    path, out_dir, steps, with_internals = job
    name = os.path.splitext(os.path.basename(path))[0]
    r = record(read_actions(path), name, f"open-loop replay of {os.path.basename(path)}", steps=steps, with_internals=with_internals)
    out = os.path.join(out_dir, name + ".json")
    tmp = out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(r, f, separators=(",", ":"))
    os.replace(tmp, out)
    return {"name": name, "steps": r["steps_completed"], "fall_step": r["fall_step"], "out": out}
