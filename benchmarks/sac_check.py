"""Our SAC against stable-baselines3's SAC, same networks, settings, budgets and seeds.

Both sides use stable-baselines3's defaults for SAC with ``MlpPolicy``: separate actor and twin
critic MLPs of 256-256 ReLU units on the flat observation (our ``sac.encoder=identity``, no
observation normalisation), Adam 3e-4 for all three losses, batch 256, tau 0.005, gamma 0.99,
100 uniform random steps first, one gradient step per environment step, learned temperature
towards -dim(A) from 1. The differences that remain are ours by design: episodes reach the replay
buffer when they end (whole-episode buffer), and seeds drive different random streams, so the
same seed does not give the same run on both sides.

Per (task, seed) it trains each side for ``--steps`` environment steps, then evaluates the
deterministic policy on 10 episodes with the same reset seeds for both. It prints one line per
run, a table of means over seeds and, with ``--plot``, the training-episode returns against
environment steps (mean over seeds).

    OPENBLAS_NUM_THREADS=1 python benchmarks/sac_check.py                 # both tasks, 3 seeds
    python benchmarks/sac_check.py --seeds 0 --json s0.json     # one process per seed, then
    python benchmarks/sac_check.py --merge s0.json s1.json --plot curves.png
    python benchmarks/sac_check.py --env Pendulum-v1 --seeds 0 --steps 3000
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from piars.experiment.stats import mean_stderr, mean_stderr_scalar
from piars.runtime.episodes import run_episode

# env -> default budget in environment steps
TASKS = {"Pendulum-v1": 10_000, "InvertedPendulum-v5": 10_000}
EVAL_EPISODES = 10
EVAL_SEED = 10_000


def evaluate(act, env_id: str) -> float:
    env = gym.make(env_id)
    returns = [run_episode(env, act, EVAL_SEED + k).episode_return for k in range(EVAL_EPISODES)]
    env.close()
    return float(np.mean(returns))


def run_sb3(env_id: str, seed: int, steps: int, learning_rate: float) -> dict:
    from stable_baselines3 import SAC
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(gym.make(env_id))
    model = SAC("MlpPolicy", env, learning_rate=learning_rate, seed=seed, verbose=0,
                device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    returns = [float(r) for r in env.get_episode_rewards()]
    lengths = np.cumsum(env.get_episode_lengths()).tolist()
    final = evaluate(lambda o: model.predict(o, deterministic=True)[0], env_id)
    return {"side": "sb3", "final_eval": final, "wall_s": wall,
            "episode_returns": returns, "episode_end_steps": lengths}


def run_ours(env_id: str, seed: int, steps: int, learning_rate: float) -> dict:
    from piars.config import load_config
    from piars.experiment.runner import Runner

    horizon = gym.spec(env_id).max_episode_steps
    cfg = load_config(None, None, [
        "algo=sac", f"env.id={env_id}", f"env.max_episode_steps={horizon}",
        f"seed={seed}", "sac.steps_per_iteration=1", "sac.encoder=identity",
        "sac.actor_hidden=[256,256]", "sac.critic_hidden=[256,256]", "sac.actor_activation=relu",
        f"sac.learning_rate={learning_rate}", "sac.batch_size=256", "sac.learning_starts=100",
        "policy.kwargs.normalize_observations=false", "replay.capacity_steps=1000000",
        "eval.episodes=0", "train.max_iterations=null", "train.progress=false"])
    returns, ends = [], []
    t0 = time.perf_counter()
    with Runner(cfg) as runner:
        # steps_per_iteration=1: an iteration is one episode, so every return is seen
        while runner.env_steps < steps:
            row = runner.iterate()
            returns.append(row["return_mean"])
            ends.append(int(row["env_steps"]))
        wall = time.perf_counter() - t0
        agent = runner.algorithm.agent
        final = evaluate(lambda o: agent.to_env(agent.act({"proprio": o}, deterministic=True)),
                         env_id)
    return {"side": "ours", "final_eval": final, "wall_s": wall,
            "episode_returns": returns, "episode_end_steps": ends}


def last_returns(run: dict, steps: int, window: float = 0.1) -> float:
    """Mean return of the training episodes that ended in the last 10% of the budget."""
    chosen = [r for r, e in zip(run["episode_returns"], run["episode_end_steps"], strict=True)
              if e > (1 - window) * steps]
    return float(np.mean(chosen)) if chosen else float("nan")


def plot(results: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = sorted({r["env"] for r in results})
    fig, axes = plt.subplots(1, len(envs), figsize=(6 * len(envs), 4), dpi=110, squeeze=False)
    for ax, env_id in zip(axes[0], envs, strict=True):
        for side, color in (("sb3", "tab:gray"), ("ours", "tab:blue")):
            runs = [r for r in results if r["env"] == env_id and r["side"] == side]
            if not runs:
                continue
            grid = np.linspace(0, max(r["steps"] for r in runs), 50)
            curves = [np.interp(grid, r["episode_end_steps"], r["episode_returns"])
                      for r in runs if r["episode_returns"]]
            mean, sem = mean_stderr(curves)
            ax.plot(grid, mean, color=color, label=f"{side} ({len(curves)} seeds)")
            if len(curves) > 1:
                ax.fill_between(grid, mean - sem, mean + sem, color=color, alpha=0.2)
        ax.set_title(env_id)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("training episode return")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=None, help="default: per task (10k)")
    p.add_argument("--learning-rate", type=float, default=3e-4, help="both sides (SB3: 3e-4)")
    p.add_argument("--side", nargs="+", default=["ours", "sb3"], choices=["ours", "sb3"])
    p.add_argument("--json", type=Path, default=None, help="also write every run here")
    p.add_argument("--plot", type=Path, default=None, help="learning curves (PNG)")
    p.add_argument("--merge", nargs="+", type=Path, default=None,
                   help="no training: table and plot from --json files of earlier runs")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    results: list[dict] = []
    if args.merge:
        for path in args.merge:
            results += json.loads(path.read_text())
        args.env = [e for e in args.env if any(r["env"] == e for r in results)]
    for env_id in args.env if not args.merge else []:
        steps = args.steps or TASKS[env_id]
        for seed in args.seeds:
            for side in args.side:
                run = (run_ours if side == "ours" else run_sb3)(env_id, seed, steps,
                                                                args.learning_rate)
                run.update(env=env_id, seed=seed, steps=steps)
                run["last10_train"] = last_returns(run, steps)
                results.append(run)
                print(f"RUN env={env_id} side={side} seed={seed} steps={steps} "
                      f"final_eval={run['final_eval']:.1f} last10_train={run['last10_train']:.1f} "
                      f"wall_s={run['wall_s']:.0f}", flush=True)
                if args.json is not None:
                    args.json.write_text(json.dumps(results))
    print("\n| task | steps | side | seeds | final eval (mean +- s.e.) | last 10% train | wall s |")
    print("|---|---|---|---|---|---|---|")
    for env_id in args.env:
        for side in args.side:
            runs = [r for r in results if r["env"] == env_id and r["side"] == side]
            if not runs:
                continue
            final_mean, final_se = mean_stderr_scalar([r["final_eval"] for r in runs])
            print(f"| {env_id} | {runs[0]['steps']} | {side} | {len(runs)} | "
                  f"{final_mean:.1f} +- {final_se:.1f} | "
                  f"{statistics.mean(r['last10_train'] for r in runs):.1f} | "
                  f"{statistics.mean(r['wall_s'] for r in runs):.0f} |")
    if args.plot is not None:
        plot(results, args.plot)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
