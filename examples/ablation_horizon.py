"""History-length and action-horizon ablation (the paper's horizon figure): short pretrainings, DDIM-5 evaluation.

    python examples/ablation_horizon.py --steps 5000 --episodes 20        # on the expert dataset
    python examples/ablation_horizon.py --smoke                           # tiny, on the sample data

Two sweeps, one pretraining per setting (the setting To = 30, Ta = 1 is shared):

* history length To in ``--history-lengths`` (1, 5, 10, 30, 50) at action horizon Ta = 1;
* action horizon Ta in ``--action-horizons`` (1, 4, 8, 16) at To = 30.

Each policy is evaluated on the velocity protocol with DDIM 5 steps, eta = 0, fixed noise.
With Ta > 1 the sampled chunk is executed open-loop: the robot plays all Ta actions before the
policy looks at the state again (as in the paper's ablation), so a chunk acts on a state up to
Ta - 1 steps old.

Runs go to ``--run-root/To<h>_Ta<a>`` and are resumed when they exist (``--steps`` must then
match); each finished setting's evaluation is cached in its run directory (``evaluation.json``)
and reused when the protocol is the same. Writes ``OUT.md``, ``OUT.json`` and ``OUT.png``
(success rate and tracking MSE against each horizon); a ``--smoke`` run writes under
``runs/smoke/`` and is not a result.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from dmloco_algos.diffusion import DiffusionBatchPolicy, DiffusionPolicy, PretrainConfig
from dmloco_algos.diffusion.config import PRETRAINED_DATASET
from dmloco_algos.diffusion.experiments import machine, parse_args, smoke_config, success_and_tracking
from dmloco_algos.diffusion.pretrain import pretrain
from dmloco_gym.evaluation import evaluate_velocity
from dmloco_gym.io import atomic_write_json


@dataclass
class Args:
    dataset: str = PRETRAINED_DATASET
    """Minari dataset to pretrain on"""
    history_lengths: str = "1,5,10,30,50"
    """To values of the first sweep (at Ta = 1)"""
    action_horizons: str = "1,4,8,16"
    """Ta values of the second sweep (at To = 30)"""
    steps: int = 5000
    """optimizer steps per pretraining (short: a full run is 20,000)"""
    batch_size: int = 512
    """pretraining batch"""
    episodes: int = 20
    """evaluation episodes per gait"""
    gaits: str = "trot,bound,pace,pronk"
    """comma-separated gaits"""
    seed: int = 0
    """pretraining and evaluation seed"""
    run_root: str = "runs/ablation_horizon"
    """one run directory per setting below this"""
    smoke: bool = False
    """tiny network, 40 steps on the sample dataset, 1 trot episode: the script runs, nothing more"""
    out: str = ""
    """output path without suffix (default examples/results/ablation_horizon, runs/smoke/... with --smoke)"""


def main() -> None:
    args = parse_args(Args, __doc__)
    torch.set_num_threads(1)
    # derived settings, once
    history_sweep = [(int(h), 1) for h in args.history_lengths.split(",")]
    action_sweep = [(30, int(a)) for a in args.action_horizons.split(",")]
    settings = list(dict.fromkeys(history_sweep + action_sweep))  # (30, 1) once
    gaits = ("trot",) if args.smoke else tuple(args.gaits.split(","))
    episodes = 1 if args.smoke else args.episodes
    run_root = Path("runs/smoke/ablation_horizon_runs" if args.smoke else args.run_root)
    out = Path(args.out or ("runs/smoke/ablation_horizon" if args.smoke else "examples/results/ablation_horizon"))

    results: dict[tuple[int, int], dict[str, float]] = {}
    for history_length, action_horizon in settings:
        config = pretrain_config(args, history_length, action_horizon)
        run_dir = run_root / f"To{history_length}_Ta{action_horizon}"
        protocol = {"gaits": list(gaits), "episodes_per_gait": episodes, "seed": args.seed, "steps": config.steps}
        results[(history_length, action_horizon)] = cached_result(run_dir, protocol) or evaluate_setting(
            config, run_dir, protocol
        )
        r = results[(history_length, action_horizon)]
        print(
            f"To={history_length} Ta={action_horizon}: success {r['success_pct']:.1f} %, tracking {r['tracking_mse']:.3f}"
        )

    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "dataset": config.dataset,
        "steps": config.steps,
        "gaits": gaits,
        "episodes_per_gait": episodes,
        "seed": args.seed,
        "smoke": args.smoke,
        "machine": machine(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "args": asdict(args),
    }
    rows = [{"history_length": h, "action_horizon": a, **results[(h, a)]} for h, a in settings]
    out.with_suffix(".json").write_text(json.dumps({"rows": rows, **meta}, indent=2) + "\n")
    out.with_suffix(".md").write_text(markdown(results, history_sweep, action_sweep, meta))
    plot(results, history_sweep, action_sweep, out.with_suffix(".png"))
    print(f"wrote {out.with_suffix('.md')} and {out.with_suffix('.png')}")


def evaluate_setting(config: PretrainConfig, run_dir: Path, protocol: dict) -> dict[str, float]:
    """Pretrain (or resume) one setting, evaluate it, and cache the result next to its run."""
    policy_path = pretrain(config, run_dir, resume=(run_dir / "checkpoint.pt").exists(), progress=False)
    policy = DiffusionBatchPolicy(DiffusionPolicy.load_checkpoint(policy_path), deterministic=True)
    success, tracking = success_and_tracking(
        evaluate_velocity(
            policy, gaits=protocol["gaits"], episodes=protocol["episodes_per_gait"], seed=protocol["seed"]
        )
    )
    result = {"success_pct": success, "tracking_mse": tracking}
    atomic_write_json(run_dir / "evaluation.json", {"protocol": protocol, **result})
    return result


def cached_result(run_dir: Path, protocol: dict) -> dict[str, float] | None:
    """The cached evaluation of a finished run under the same protocol (None: evaluate again)."""
    path = run_dir / "evaluation.json"
    if not (run_dir / "policy.pt").exists() or not path.exists():
        return None
    saved = json.loads(path.read_text())
    if saved.get("protocol") != protocol:
        return None
    return {"success_pct": saved["success_pct"], "tracking_mse": saved["tracking_mse"]}


def pretrain_config(args: Args, history_length: int, action_horizon: int) -> PretrainConfig:
    common = dict(history_length=history_length, action_horizon=action_horizon, seed=args.seed)
    if args.smoke:
        return smoke_config(**common)
    return PretrainConfig(
        dataset=args.dataset,
        steps=args.steps,
        batch_size=args.batch_size,
        warmup_steps=min(500, args.steps // 10),
        **common,
    )


def markdown(results: dict, history_sweep: list, action_sweep: list, meta: dict) -> str:
    lines = [
        "# History-length and action-horizon ablation",
        "",
        f"Pretrained {meta['steps']} steps on `{meta['dataset']}` per setting; velocity protocol with DDIM-5 "
        f"(eta = 0, fixed noise), {meta['episodes_per_gait']} episodes per gait ({', '.join(meta['gaits'])}), "
        f"seed {meta['seed']}. Action chunks (Ta > 1) are executed open-loop.",
        "",
    ]
    if meta["smoke"]:
        lines += ["**Smoke run** (tiny network, 40 steps on the 4-episode sample dataset): not a result.", ""]
    for title, sweep, column in (
        ("History length (Ta = 1)", history_sweep, 0),
        ("Action horizon (To = 30)", action_sweep, 1),
    ):
        lines += [f"## {title}", "", "| horizon | success % | tracking MSE (m²/s²) |", "|---|---|---|"]
        for setting in sweep:
            r = results[setting]
            lines.append(f"| {setting[column]} | {r['success_pct']:.1f} | {r['tracking_mse']:.3f} |")
        lines.append("")
    return "\n".join(lines)


def plot(results: dict, history_sweep: list, action_sweep: list, path: Path) -> None:
    """Two panels like the paper's: success rate (bars) and tracking MSE (line) against each horizon."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(9, 3.5), constrained_layout=True)
    for axis, sweep, column, label in (
        (axes[0], history_sweep, 0, "history length (Ta = 1)"),
        (axes[1], action_sweep, 1, "action horizon (To = 30)"),
    ):
        ticks = [str(setting[column]) for setting in sweep]
        axis.bar(ticks, [results[s]["success_pct"] for s in sweep], color="tab:blue", alpha=0.7)
        axis.set_ylim(0, 105)
        axis.set_xlabel(label)
        axis.set_ylabel("success rate (%)", color="tab:blue")
        twin = axis.twinx()
        twin.plot(ticks, [results[s]["tracking_mse"] for s in sweep], color="tab:red", marker="o")
        twin.set_ylabel("tracking MSE (m²/s²)", color="tab:red")
    figure.suptitle("DMLoco-Gym: stability and tracking error against the horizons")
    figure.savefig(path, dpi=120)
    plt.close(figure)


if __name__ == "__main__":
    main()
