"""How large normalised observations get: a run's ARS statistics applied to fresh rollouts.

    piars train --preset piars_quick env.id=piars/UnevenSteppingStones-v1 \\
        train.max_episodes=96 eval.every=100 --run-dir runs/norm --workers 1
    python benchmarks/normalizer_range.py runs/norm --steps 4000

Loads the run's latest checkpoint (its policy and the ARS engine's observation statistics),
rolls its policy out on the run's task for ``--steps`` policy steps (fresh seeds), and prints
per observation key the largest |(obs - mean) / std| under two std rules:
- ``tiny_std_as_1``: a std below 1e-8 taken as 1, no floor otherwise (the rule the ARS engine
  had before `piars.normalization.NORMALIZER_MIN_STD`, `floored_std` with min_std None);
- ``floored``: std floored at ``NORMALIZER_MIN_STD`` (the rule of every normaliser now), before
  the clip at ``NORMALIZER_CLIP``, with the share of entries the clip cuts.
"""

from __future__ import annotations

import argparse

from piars.runtime.threads import limit_threads

limit_threads()

import numpy as np  # noqa: E402

from piars.experiment.checkpoint import load_checkpoint  # noqa: E402
from piars.experiment.run_folder import load_trained_policy  # noqa: E402
from piars.normalization import (  # noqa: E402
    NORMALIZER_CLIP,
    NORMALIZER_MIN_STD,
    ObservationNormalizer,
    floored_std,
)
from piars.runtime.noise import derive_seed  # noqa: E402
from piars.runtime.rollout import make_env  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=123)
    args = parser.parse_args()
    trained = load_trained_policy(args.run_dir)
    if trained.snapshot is None:
        raise SystemExit(f"{args.run_dir}: its ARS variant keeps no observation statistics")
    # The statistics themselves, before any rule: the moments in the checkpoint.
    normalizer = ObservationNormalizer()
    normalizer.load_state_dict(
        load_checkpoint(trained.checkpoint)["state"]["algorithm"]["normalizer"])
    mean = {key: m.mean for key, m in normalizer.moments.items()}
    raw_std = {key: np.sqrt(m.variance()) for key, m in normalizer.moments.items()}
    cfg = trained.config
    env = make_env(cfg.env.id, cfg.env.kwargs, cfg.env.max_episode_steps)
    largest = {key: [0.0, 0.0, 0, 0] for key in mean}  # old, floored, clipped, entries
    steps, episode = 0, 0
    while steps < args.steps:
        obs, _ = env.reset(seed=derive_seed(args.seed, 0, episode))
        episode += 1
        done = False
        while not done and steps < args.steps:
            for key in mean:
                value = np.asarray(obs[key] if key else obs, dtype=np.float64)
                deviation = np.abs(value - mean[key])
                std = raw_std[key]
                old = deviation / floored_std(std, None)
                floored = deviation / floored_std(std, NORMALIZER_MIN_STD)
                entry = largest[key]
                entry[0] = max(entry[0], float(old.max()))
                entry[1] = max(entry[1], float(floored.max()))
                entry[2] += int((floored > NORMALIZER_CLIP).sum())
                entry[3] += floored.size
            obs, _, terminated, truncated, _ = env.step(trained.act(obs))
            done = terminated or truncated
            steps += 1
    env.close()
    print(f"{args.run_dir}: iteration {trained.iteration}, {steps} steps over {episode} episodes "
          f"of {cfg.env.id}")
    for key, (old, floored, clipped, count) in sorted(largest.items()):
        print(f"NORMALISED key={key or 'flat'} max_tiny_std_as_1={old:.3g} "
              f"max_floored={floored:.3g} clipped_share={clipped / max(count, 1):.2e} "
              f"(floor {NORMALIZER_MIN_STD}, clip {NORMALIZER_CLIP})", flush=True)


if __name__ == "__main__":
    main()
