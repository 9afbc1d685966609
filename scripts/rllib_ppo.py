"""Recipe: RLlib PPO (new API stack) on a gfm_env id, through ``gym.make_vec`` and the id's
``vector_entry_point`` (one batched simulation per env runner step).

RLlib is not among the project's dependencies: ``ray[rllib]==2.61.0`` pins
``gymnasium==1.2.2``, older than the Gymnasium the project is tested on. Run it from a venv
of its own that sees this project's packages behind its own (what the slow test does)::

    python -m venv .venv-rllib
    .venv-rllib/bin/pip install "ray[rllib]==2.61.0"
    echo "import site; site.addsitedir('$(.venv/bin/python -c 'import site; print(site.getsitepackages()[0])')')" \\
        > "$(.venv-rllib/bin/python -c 'import site; print(site.getsitepackages()[0])')/zz_gfm_env.pth"
    OPENBLAS_NUM_THREADS=1 .venv-rllib/bin/python scripts/rllib_ppo.py --iterations 5

Reset semantics: RLlib's env runners use Gymnasium's next-step autoreset, which
:class:`gfm_env.env.DroopTuningVectorEnv` implements natively: the step after an episode
ends resets that lane and returns its first observation without simulating it (only the
other lanes' events are simulated), so no event is spent on a lane that only resets.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="gfm_env/DroopTuningRandom-v2")
    parser.add_argument("--iterations", type=int, default=5, help="PPO training iterations")
    parser.add_argument("--num-envs", type=int, default=8, help="lanes of the one vector env")
    parser.add_argument("--n-events", type=int, default=60, help="events per episode")
    parser.add_argument("--batch", type=int, default=240, help="events per training iteration")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the iterations' returns as JSON here")
    args = parser.parse_args(argv)
    from gfm_env.experiments.flags import require_positive

    require_positive(parser, args, "iterations", "num_envs", "n_events", "batch")

    import gymnasium as gym
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig

    import gfm_env  # noqa: F401 - registers the ids in this process

    env_id = args.env if ":" in args.env else f"gfm_env:{args.env}"  # env runners import gfm_env themselves
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        config = (PPOConfig()
                  .environment(env_id, env_config={"n_events": args.n_events})
                  .env_runners(num_env_runners=0, num_envs_per_env_runner=args.num_envs,
                               gym_env_vectorize_mode=gym.VectorizeMode.VECTOR_ENTRY_POINT,
                               rollout_fragment_length=max(1, args.batch // args.num_envs))
                  .training(train_batch_size_per_learner=args.batch, minibatch_size=min(60, args.batch),
                            num_epochs=5, gamma=0.9, lr=3e-4)
                  .debugging(seed=args.seed))
        algo = config.build_algo()
        history = []
        for it in range(args.iterations):
            result = algo.train()
            runners = result.get("env_runners", {})
            row = {"iteration": it + 1,
                   "events": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                   "episode_return_mean": runners.get("episode_return_mean")}
            history.append(row)
            print(json.dumps(row))
        algo.stop()
    finally:
        ray.shutdown()
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"env": args.env, "args": vars(args), "history": history}, fh, indent=2)


if __name__ == "__main__":
    main()
