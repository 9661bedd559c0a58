"""``python -m musclepat.opensim``: does an agent transfer to the 2017 env?

  eval AGENT [--best] [--episodes N] [--conditions round1|round2] [--jobs J] [--json]
       [--step-seconds S] [--episode-seconds S]
      closed-loop episodes in OpenSim, each beside the same course in musclepat
  check-adapter ACTIONS.csv [--steps 200] [--json]
      the observation adapter's feature frame against musclepat's own on shared states
  record ACTIONS.csv... --out DIR [--steps 300] [--internals] [--jobs J]
      open-loop OpenSim rollouts of recorded excitations (``musclepat harvest --actions-out``),
      as the reference files ``musclepat env compare DIR`` replays
"""

import argparse
import json
import sys


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m musclepat.opensim", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("eval", help="an agent's distance and falls in OpenSim, beside musclepat's on the same courses")
    e.add_argument("agent", help="an agent folder of any learner (DDPG, DQN, DecQN, PPO, SAC)")
    e.add_argument("--best", action="store_true", help="the validation-kept weights (best/)")
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--conditions", choices=["round1", "round2"], help="a 2017 round's conditions instead of the agent's own")
    e.add_argument("--first-seed", type=int, default=0, help="course seed of the first episode (the 2017 draw)")
    e.add_argument("--jobs", type=int, default=1, help="episodes run at once (one per core)")
    e.add_argument("--json", action="store_true", help="one JSON object")
    e.add_argument("--step-seconds", type=float, default=60.0, help="a step longer than this ends its episode as stalled")
    e.add_argument("--episode-seconds", type=float, default=1800.0, help="an episode longer than this ends as stalled")
    r = sub.add_parser("record", help="open-loop OpenSim rollouts of recorded excitations")
    r.add_argument("actions", nargs="+", help="CSV files, a row of 18 excitations per control step")
    r.add_argument("--out", required=True)
    r.add_argument("--steps", type=int, default=300)
    r.add_argument("--internals", action="store_true", help="also each step's muscle states and foot forces")
    r.add_argument("--jobs", type=int, default=1)
    c = sub.add_parser("check-adapter", help="the observation adapter against musclepat's own frames on shared states")
    c.add_argument("actions", help="a CSV of excitations musclepat steps (difficulty 0)")
    c.add_argument("--steps", type=int, default=200)
    c.add_argument("--json", action="store_true")
    a = p.parse_args(argv)

    import opensim

    opensim.Logger.setLevelString("error")
    opensim.Logger.removeFileSink()
    if a.command == "check-adapter":
        from .adapter import check
        from .record import read_actions

        worst = check(read_actions(a.actions), steps=a.steps)
        rows = sorted(worst.items(), key=lambda kv: -kv[1][0])
        if a.json:
            print(json.dumps({n: {"max_abs_diff": d, "step": k} for n, (d, k) in rows}))
        else:
            print(f"{'feature (normalised)':<24} {'largest |adapter - musclepat|':>30}  at step")
            for n, (d, k) in rows:
                print(f"{n:<24} {d:>30.2e}  {k}")
        return 0
    if a.command == "eval":
        from .transfer import evaluate

        if a.episodes < 1:
            p.error("--episodes must be at least 1")
        def progress(r):
            o, m = r["opensim"], r["musclepat"]
            print(
                f"course {r['seed']}: OpenSim {o['distance']:.2f} m in {o['steps']} steps{' (fell)' if o['fell'] else ''}"
                f"{' (stalled)' if o['stalled'] else ''}, slowest step {o['slowest_step'][0]} ({o['slowest_step'][1]:.1f} s); "
                f"musclepat {m['distance']:.2f} m{' (fell)' if m['fell'] else ''}, {m['release_rebounds']} release rebounds",
                file=sys.stderr,
                flush=True,
            )

        if a.step_seconds <= 0 or a.episode_seconds <= 0:
            p.error("--step-seconds and --episode-seconds must be > 0")
        res = evaluate(
            a.agent,
            a.best,
            a.episodes,
            a.conditions,
            a.first_seed,
            a.jobs,
            progress,
            step_seconds=a.step_seconds,
            episode_seconds=a.episode_seconds,
        )
        if a.json:
            print(json.dumps(res))
        else:
            lo, hi = res["distance_ci95"]
            mlo, mhi = res["musclepat_distance_ci95"]
            print(f"{a.agent}{' (best)' if a.best else ''}: {res['episodes']} episodes, difficulty {res['difficulty']}, {res['max_obstacles']} obstacles")
            print(f"  OpenSim (2017 RunEnv): {res['mean_distance']:.2f} m ({lo:.2f}-{hi:.2f}), {res['falls']} falls, {res['stalled']} stalled")
            print(f"  musclepat, same courses: {res['musclepat_mean_distance']:.2f} m ({mlo:.2f}-{mhi:.2f}), {res['musclepat_falls']} falls, {res['musclepat_release_rebounds']:.1f} release rebounds an episode")
    else:
        import os

        from .record import record_file

        os.makedirs(a.out, exist_ok=True)
        jobs = [(f, a.out, a.steps, a.internals) for f in a.actions]
        if a.jobs > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(a.jobs) as pool:
                done = pool.map(record_file, jobs, chunksize=1)
        else:
            done = [record_file(j) for j in jobs]
        for d in done:
            print(json.dumps(d))
    return 0


if __name__ == "__main__":
    sys.exit(main())
