"""Behaviour cloning on an offline dataset's learned keypoints, evaluated on the env.

    .venv/bin/python scripts/behaviour_cloning.py                      # walker, expert, learned_kp
    .venv/bin/python scripts/behaviour_cloning.py --observation joints --json bc.json

Reads the train split's whole episodes (``datasets.load(..., kind="episodes")``), fits an MLP
from one observation to the logged action (mean squared error), then runs it deterministically
for --episodes episodes on that observation's task (the exact version the dataset's observations
were made with) and prints its mean return beside the dataset's own.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch  # before dm_control (kpbench): see the README's notes on CUDA builds

from kpbench import datasets, registry
from kpbench.evaluation import EVALUATION_SEED, run_episodes
from kpbench.fileio import portable_path
from kpbench.vector import make_vec


def training_pairs(episodes: datasets.Episodes, key: str) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """(observation, action) of every step, and each episode's return."""
    observations, actions, returns = [], [], []
    for episode in episodes:
        observations.append(episode.observations[key][:-1])  # the last observation has no action
        actions.append(episode.actions)
        returns.append(episode.episode_return)
    return np.concatenate(observations), np.concatenate(actions), returns


def fit(x: np.ndarray, y: np.ndarray, epochs: int, seed: int) -> torch.nn.Module:
    """An MLP (256, 256, tanh output) on standardized inputs, fitted with Adam."""
    torch.manual_seed(seed)
    mean, std = x.mean(0), x.std(0) + 1e-6
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, 256),
        torch.nn.ReLU(),
        torch.nn.Linear(256, y.shape[1]),
        torch.nn.Tanh(),
    )
    inputs = torch.as_tensor((x - mean) / std, dtype=torch.float32)
    targets = torch.as_tensor(y, dtype=torch.float32)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for batch in torch.randperm(len(inputs), generator=generator).split(256):
            loss = torch.nn.functional.mse_loss(net(inputs[batch]), targets[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    net.eval()
    scale = (torch.as_tensor(mean, dtype=torch.float32), torch.as_tensor(std, dtype=torch.float32))

    class Standardized(torch.nn.Module):
        def forward(self, observation: torch.Tensor) -> torch.Tensor:
            return net((observation - scale[0]) / scale[1])

    return Standardized()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="walker-black-offline-expert-50k-v0", help="catalogue name or .h5 file")
    parser.add_argument("--observation", default="learned_kp", choices=["joints", "true_kp", "learned_kp"])
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the report here")
    args = parser.parse_args()
    torch.set_num_threads(1)  # a small MLP: a second thread costs more than it gains here

    started = time.perf_counter()
    episodes = datasets.load(args.dataset, split="train", kind="episodes", observations=[args.observation])
    (task_id,) = episodes.task_ids
    x, y, dataset_returns = training_pairs(episodes, args.observation)
    loaded = time.perf_counter()
    policy = fit(x, y, args.epochs, args.seed)
    fitted = time.perf_counter()
    envs = make_vec(task_id, args.episodes, "async")
    try:
        with torch.no_grad():
            returns = run_episodes(
                envs, lambda o: policy(torch.as_tensor(o, dtype=torch.float32)).numpy(), EVALUATION_SEED
            )
    finally:
        envs.close()
    done = time.perf_counter()
    report = {
        "dataset": portable_path(args.dataset),
        "task": registry.spec(task_id).id,
        "observation": args.observation,
        "training_steps": len(x),
        "dataset_return": {"mean": float(np.mean(dataset_returns)), "std": float(np.std(dataset_returns))},
        "bc_return": {"mean": float(np.mean(returns)), "std": float(np.std(returns)), "episodes": args.episodes},
        "seconds": {
            "load": round(loaded - started, 1),
            "fit": round(fitted - loaded, 1),
            "evaluate": round(done - fitted, 1),
        },
    }
    print(f"{'':24} {'mean return':>12} {'std':>7}")
    print(f"{'dataset (train split)':24} {np.mean(dataset_returns):12.1f} {np.std(dataset_returns):7.1f}")
    print(f"{'BC on ' + args.observation:24} {np.mean(returns):12.1f} {np.std(returns):7.1f}")
    print(
        f"{len(x)} steps of {task_id}; load {report['seconds']['load']} s, fit {report['seconds']['fit']} s, "
        f"evaluate {report['seconds']['evaluate']} s"
    )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(report, handle, indent=2)


if __name__ == "__main__":
    main()
