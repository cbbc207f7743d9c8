"""The reference baselines as committed data: ``kpbench baselines collect`` copies finished runs
(a sweep's ``<task>/seed<S>/``) into ``baselines/results/<task>-seed<S>.json`` and
``baselines/policies/<task>-seed<S>.onnx``; ``kpbench baselines report`` turns those results into
the learning-curve figure (mean +- std over seeds, one panel per robot and observation family)
and ``RESULTS.md``: the results table beside the study's Table 2 and CleanRL's PPO, the
generalization table (textured -> held-out textures) and the hand-kept ``VERDICTS.md``."""

from __future__ import annotations

import json
import os
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np

from kpbench.errors import KpbenchError, MissingFileError
from kpbench.fileio import atomic_path, file_sha256, write_json_atomic
from kpbench.rl.config import observation_family, run_name

# The study's Table 2 (Gym's reward scale, 5M steps, 5 seeds) and CleanRL's PPO on dm_control at
# 1M steps (3 seeds): references, not comparable numbers - the study's scale is not 0-1000.
STUDY_TABLE_2 = {
    ("cheetah", "joints"): "4085 ± 1017",
    ("cheetah", "true-kp"): "2126 ± 1551",
    ("cheetah", "learned-kp"): "4346 ± 534",
    ("walker", "joints"): "3327 ± 1847",
    ("walker", "true-kp"): "3505 ± 1812",
    ("walker", "learned-kp"): "2844 ± 1907",
}
VERDICTS = "VERDICTS.md"  # beside RESULTS.md: appended to it as it is
CLEANRL_1M = {"cheetah": "432.6 ± 82.5", "walker": "392.5 ± 56.3"}
OBSERVATIONS = ("joints", "true-kp", "learned-kp", "learned-kp+confidence", "pixels")


class PolicyMismatchError(KpbenchError):
    """A run's policy file that is not the one its result records (another run's, or newer)."""


def collect(runs: str | os.PathLike, baselines: str | os.PathLike) -> list[Path]:
    """Copies every finished run under ``runs`` into ``baselines``; returns the result files.
    Every run's policies are checked against the sha256 its result records before anything is
    copied, so that a result is never committed beside another policy than its own."""
    runs, baselines = Path(runs), Path(baselines)
    if not runs.is_dir():
        raise MissingFileError(f"{runs}: no such folder (expected a sweep's output, <task>/seed<S>/result.json)")
    finished = [(path, json.loads(path.read_text())) for path in sorted(runs.glob("*/seed*/result.json"))]
    for result_path, result in finished:
        _check_policies(result_path, result)
    copied = []
    for result_path, result in finished:
        name = f"{run_name(result['task'])}-seed{result['seed']}"
        with atomic_path(baselines / "policies" / f"{name}.onnx") as temporary:
            shutil.copyfile(result_path.parent / result["policy"], temporary)
        kept = []
        for at in result.get("policies_at", []):  # policy-300k.onnx -> <name>-300k.onnx
            kept_name = f"{name}-{at['policy'].removeprefix('policy-')}"
            with atomic_path(baselines / "policies" / kept_name) as temporary:
                shutil.copyfile(result_path.parent / at["policy"], temporary)
            kept.append({**at, "policy": f"../policies/{kept_name}"})
        result = {**result, "policy": f"../policies/{name}.onnx", **({"policies_at": kept} if kept else {})}
        write_json_atomic(baselines / "results" / f"{name}.json", result)
        copied.append(baselines / "results" / f"{name}.json")
    return copied


def _check_policies(result_path: Path, result: dict) -> None:
    """Each policy ``result`` names is there and has the sha256 the result records."""
    for entry in (
        {"policy": result.get("policy"), "policy_sha256": result.get("policy_sha256")},
        *result.get("policies_at", []),
    ):
        path, recorded = result_path.parent / str(entry["policy"]), entry.get("policy_sha256")
        if not recorded:
            raise PolicyMismatchError(
                f"{result_path} records no policy_sha256 for {entry['policy']}: it cannot be told apart from another "
                "run's policy; train the run again with this kpbench"
            )
        if not path.is_file():
            raise MissingFileError(f"{path}: missing, though {result_path} names it")
        actual = file_sha256(path)
        if actual != recorded:
            raise PolicyMismatchError(
                f"{path} (sha256 {actual[:12]}...) is not the policy {result_path} records "
                f"(sha256 {recorded[:12]}...): the folder mixes two runs; train it again (kpbench train --restart) "
                "or restore its own policy"
            )


def load_results(results: str | os.PathLike) -> dict[tuple[str, str, str], list[dict]]:
    """Results grouped by (domain, observation, background), seeds in order. Where runs of several
    task versions are kept, only the newest version's count: the others are a different task."""
    grouped: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for path in sorted(Path(results).glob("*.json")):
        result = json.loads(path.read_text())
        task = result["task"]
        grouped[(task["domain"], observation_family(task), task["background"])].append(result)
    for key, runs in grouped.items():
        newest = max(r["task"]["version"] for r in runs)
        grouped[key] = sorted((r for r in runs if r["task"]["version"] == newest), key=lambda r: r["seed"])
    return dict(grouped)


def _curve(runs: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluation return at the env steps every run reached: steps, mean, std over seeds."""
    common = sorted(set.intersection(*({e["env_steps"] for e in r["evaluations"]} for r in runs)))
    values = np.array([[_mean_at(r, s) for s in common] for r in runs])
    return np.array(common), values.mean(axis=0), values.std(axis=0)


def _mean_at(run: dict, steps: int) -> float | None:
    return next((e["mean"] for e in run["evaluations"] if e["env_steps"] == steps), None)


def table(grouped: dict[tuple[str, str, str], list[dict]]) -> str:
    """Markdown: final evaluation return per task (mean ± std over seeds), at each task's budget
    and at the budget that all tasks of the robot reached, beside the references."""
    lines = [
        "| task | seeds | env steps | return (mean ± std) | at common budget | study Table 2 (Gym scale, 5M) "
        "| CleanRL PPO 1M |",
        "|---|---|---|---|---|---|---|",
    ]
    for domain in ("cheetah", "walker"):
        keys = [k for k in grouped if k[0] == domain and k[2] == "black"]
        if not keys:
            continue
        common = min(min(r["env_steps"] for r in grouped[k]) for k in keys)
        for observation in OBSERVATIONS:
            runs = grouped.get((domain, observation, "black"))
            if not runs:
                continue
            finals = np.array([r["final"]["mean"] for r in runs])
            steps = min(r["env_steps"] for r in runs)
            at_common = [_mean_at(r, common) for r in runs]
            common_text = "-"
            if None not in at_common:
                common_text = f"{np.mean(at_common):.1f} ± {np.std(at_common):.1f} ({common:,})"
            lines.append(
                f"| {run_name(runs[0]['task'])} | {len(runs)} | {steps:,} | {finals.mean():.1f} ± {finals.std():.1f} "
                f"| {common_text} | {STUDY_TABLE_2.get((domain, observation), '-')} | {CLEANRL_1M[domain]} |"
            )
    return "\n".join(lines)


def generalization_table(grouped: dict[tuple[str, str, str], list[dict]]) -> str:
    """Markdown: each run family trained on ``textured`` backgrounds, its final return there and on
    the held-out textures it never saw (mean ± std over seeds); empty if there is none."""
    lines = []
    for key, runs in sorted(grouped.items()):
        heldout = [r.get("heldout") for r in runs]
        if key[2] != "textured" or None in heldout:
            continue
        trained = np.array([r["final"]["mean"] for r in runs])
        held = np.array([h["mean"] for h in heldout])
        steps = min(r["env_steps"] for r in runs)
        lines.append(
            f"| {run_name(runs[0]['task'])} | {heldout[0]['task']} | {len(runs)} | {steps:,} "
            f"| {trained.mean():.1f} ± {trained.std():.1f} | {held.mean():.1f} ± {held.std():.1f} "
            f"| {(held - trained).mean():+.1f} |"
        )
    if not lines:
        return ""
    head = (
        "| trained on | evaluated on | seeds | env steps | return, textured | return, held-out | held-out - textured |"
    )
    return "\n".join([head, "|---|---|---|---|---|---|---|", *lines])


def plot(grouped: dict[tuple[str, str, str], list[dict]], path: str | os.PathLike) -> dict[str, list[str]]:
    """Writes the learning curves of ``grouped`` runs to ``path``: one panel per robot (rows) and
    observation family (columns), the mean over seeds with a ±1 std band, on black and, where
    trained there, on ``textured`` backgrounds, whose final policies' held-out-texture return is a
    marker with a ±1 std bar; every panel but joints' has the black joints curve (dashed) that the
    study compares with, and the confidence panels the plain learned-kp curve (dotted) too. Each
    legend sits below its panel, never over a curve. Returns each panel's title and legend labels."""
    import matplotlib.pyplot as plt

    figure, legends = figure_of(grouped)
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110)
    plt.close(figure)
    return legends


def figure_of(grouped: dict[tuple[str, str, str], list[dict]]):
    """The learning-curve figure that ``plot`` writes, and each panel's title and legend labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    domains = ("cheetah", "walker")
    legends: dict[str, list[str]] = {}
    backgrounds = ("black", "textured")
    families = [o for o in OBSERVATIONS if any((d, o, b) in grouped for d in domains for b in backgrounds)]
    families = families or ["joints"]
    figure, axes = plt.subplots(
        len(domains),
        len(families),
        figsize=(3.6 * len(families), 9.0),
        sharey="row",
        squeeze=False,
        layout="constrained",
    )
    for row, domain in enumerate(domains):
        for column, observation in enumerate(families):
            axis = axes[row][column]
            # the curves this family is compared with: joints, and plain learned-kp for confidence
            for reference, style in (("joints", "--"), ("learned-kp", ":")):
                others = grouped.get((domain, reference, "black"))
                if others and observation != reference and (reference == "joints" or "+" in observation):
                    steps, mean, _ = _curve(others)
                    axis.plot(steps / 1e6, mean, color="0.45", linestyle=style, label=reference)
            for background in backgrounds:
                runs = grouped.get((domain, observation, background))
                if runs:
                    _plot_runs(axis, runs)
            axis.set_title(f"{domain} ({'run' if domain == 'cheetah' else 'walk'}): {observation}", fontsize=10)
            axis.grid(alpha=0.3)
            legends[axis.get_title()] = axis.get_legend_handles_labels()[1]
            if legends[axis.get_title()]:  # a panel with no runs yet stays empty; below it, off the curves
                axis.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=8, frameon=False)
            axis.set_xlabel("env steps (millions)")
        axes[row][0].set_ylabel("evaluation return")
    figure.suptitle(
        "kpbench reference PPO (rsl-rl, the study's Table 1), black and textured backgrounds: mean ± std "
        "over seeds (10 deterministic episodes each); marker: the textured runs on held-out textures",
        fontsize=10,
    )
    return figure, legends


def _plot_runs(axis, runs: list[dict]) -> None:
    """One task's curve with its band; for runs with a held-out evaluation, that final return too."""
    steps, mean, std = _curve(runs)
    line = axis.plot(steps / 1e6, mean, label=f"{run_name(runs[0]['task'])} ({len(runs)} seeds)")[0]
    axis.fill_between(steps / 1e6, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    held = [r["heldout"]["mean"] for r in runs if r.get("heldout")]
    if len(held) == len(runs):
        axis.errorbar(
            [steps[-1] / 1e6],
            [np.mean(held)],
            yerr=[np.std(held)],
            color=line.get_color(),
            marker="D",
            capsize=3,
            linestyle="none",
            label="  its final policies, held-out textures",
        )


def report(results: str | os.PathLike, out: str | os.PathLike) -> str:
    """Writes ``out/learning_curves.png`` and ``out/RESULTS.md``; returns the table."""
    grouped = load_results(results)
    if not grouped:
        raise MissingFileError(f"{results}: no result files (run kpbench baselines collect first)")
    out = Path(out)
    plot(grouped, out / "learning_curves.png")
    text = table(grouped)
    generalization = generalization_table(grouped)
    sections = [
        "# Reference PPO results",
        "Generated by `kpbench baselines report`; evaluation return = mean of 10 deterministic episodes on "
        "fixed evaluation seeds, then mean ± std over training seeds.",
        text,
        "![learning curves](learning_curves.png)",
    ]
    if generalization:
        sections += ["## Generalization: trained on textured backgrounds, evaluated on held-out ones", generalization]
    verdicts = out / VERDICTS
    if verdicts.is_file():  # the maintainers' reading of the numbers, kept by hand beside them
        sections.append(verdicts.read_text().strip())
    with atomic_path(out / "RESULTS.md") as temporary:
        temporary.write_text("\n\n".join(sections) + "\n")
    return "\n\n".join(part for part in (text, generalization) if part)
