"""The paper's Table 1 (velocity tracking per gait, every method), ours beside the paper's, cell by cell.

    python examples/reproduce_table1.py                                  # assemble (no evaluation)
    python examples/reproduce_table1.py --run bet                        # re-run one method, seeds 0 and 1
    python examples/reproduce_table1.py --run diffuseloco --policy runs/diffuseloco/policy.pt

Assembles from per-method result JSONs (``dmloco evaluate --json``): for each method and seed,
``examples/results/table1/<method>.json`` (seed 0) or ``<method>_seed<N>.json``, else the file
the README already cites for it (:data:`METHODS`, e.g. ``dmloco_finetuned.json`` for DMLoco). A
method without a result shows as "not yet run", never as a number. ``--run METHOD`` evaluates one
method through ``dmloco evaluate`` (the velocity protocol, 100 episodes per gait, randomization on,
the same episodes for every method) and writes its JSONs into ``table1/``; then the table is
assembled. Writes ``table1/table1.md`` and ``table1/table1.png`` (a heat table).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dmloco_gym.io import atomic_write_text  # noqa: E402

GAITS: tuple[str, ...] = ("trot", "bound", "pace", "pronk")
ROWS: tuple[str, ...] = (*GAITS, "total")
NOT_RUN: str = "not yet run"
RESULTS = Path("examples/results")


@dataclass(frozen=True)
class Method:
    """One column of Table 1.

    :param key: file stem under ``table1/`` and the ``--run`` name.
    :param title: the column title (the paper's name).
    :param policy: the ``dmloco evaluate --policy`` that runs it ("" where the project has none).
    :param task: the evaluation protocol (``velocity``; ``language``: goals decoded from the test instructions).
    :param paper: the paper's (success %, tracking MSE) per gait and total; empty for a column of ours only.
    :param cited: seed -> a result file the README already cites (read when ``table1/`` has none).
    """

    key: str
    title: str
    policy: str
    task: str = "velocity"
    paper: dict[str, tuple[float, float]] = field(default_factory=dict)
    cited: dict[int, str] = field(default_factory=dict)


def _paper(success: Sequence[float], mse: Sequence[float]) -> dict[str, tuple[float, float]]:
    return {row: (s, m) for row, s, m in zip(ROWS, success, mse)}


METHODS: tuple[Method, ...] = (
    Method("bet", "BeT", "bet", paper=_paper((94, 91, 88, 86, 89.75), (0.23, 0.22, 0.25, 0.42, 0.28))),
    Method(
        "diffuseloco",
        "DiffuseLoco",
        "diffuseloco",
        paper=_paper((100, 98, 99, 98, 98.75), (0.15, 0.16, 0.16, 0.36, 0.21)),
    ),
    Method("wtw", "WTW", "wtw", paper=_paper((100, 100, 100, 100, 100), (0.14, 0.11, 0.16, 0.27, 0.17))),
    Method("cassi", "Cassi", "cassi", paper=_paper((100, 100, 98, 99, 99.25), (0.14, 0.13, 0.18, 0.38, 0.21))),
    Method(
        "dmloco",
        "DMLoco",
        "dmloco",
        paper=_paper((100, 100, 100, 100, 100), (0.10, 0.10, 0.13, 0.31, 0.14)),
        cited={0: "dmloco_finetuned.json", 1: "dmloco_finetuned_seed1.json"},
    ),
    Method(
        "dmloco-lang",
        "DMLoco-lang",
        "dmloco-lang",
        task="language",
        paper=_paper((100, 100, 100, 100, 100), (0.17, 0.14, 0.13, 0.33, 0.19)),
        cited={0: "dmloco_lang.json", 1: "dmloco_lang_seed1.json"},
    ),
    Method(
        "dmloco-pretrained",
        "DMLoco pretrained",
        "dmloco-pretrained",
        cited={0: "dmloco_pretrained.json", 1: "dmloco_pretrained_seed1.json"},
    ),
)
"""Table 1's columns (the paper's six, then our pretrained stage), with the paper's numbers (its Table 1)."""
SEEDS: tuple[int, ...] = (0, 1)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=RESULTS, help="the results folder (table1/ inside it)")
    parser.add_argument("--run", choices=[m.key for m in METHODS], help="re-run this method's evaluation first")
    parser.add_argument("--policy", help="with --run: the policy to evaluate (default: the method's named policy)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS), help="with --run: protocol seeds")
    parser.add_argument("--episodes", type=int, default=100, help="with --run: episodes per gait")
    return parser.parse_args(argv)


def result_path(results: Path, key: str, seed: int) -> Path:
    """Where ``--run`` writes a method's result for ``seed``."""
    return results / "table1" / (f"{key}.json" if seed == 0 else f"{key}_seed{seed}.json")


def load_result(results: Path, method: Method, seed: int) -> dict | None:
    """The method's result JSON for ``seed`` (``table1/`` first, then the cited file), or None."""
    for path in (
        result_path(results, method.key, seed),
        *([results / method.cited[seed]] if seed in method.cited else []),
    ):
        if path.is_file():
            result = json.loads(path.read_text())
            if result.get("task") != method.task:
                raise ValueError(
                    f"{path} is a {result.get('task')!r} result; {method.title} is evaluated on {method.task!r}"
                )
            return result
    return None


def cell_values(result: dict, row: str) -> tuple[float, float]:
    """(success %, tracking MSE) of a result's gait ``row`` (or its total)."""
    entry = result["total"] if row == "total" else result["per_gait"][row]
    return 100.0 * entry["success_rate"], entry["tracking_mse"]


def assemble(results: Path, methods: Sequence[Method] = METHODS, seeds: Sequence[int] = SEEDS) -> dict:
    """Per method: ``seeds`` found, and per row the values of each seed found (None where not run)."""
    table: dict = {}
    for method in methods:
        found = {seed: r for seed in seeds if (r := load_result(results, method, seed)) is not None}
        table[method.key] = {
            "seeds": sorted(found),
            "episodes": sorted({r.get("episodes") for r in found.values()}),
            "rows": {row: [cell_values(found[seed], row) for seed in sorted(found)] for row in ROWS},
        }
    return table


def _ours(values: list[tuple[float, float]], metric: int) -> str:
    if not values:
        return NOT_RUN
    return " / ".join(_format(v[metric], metric) for v in values)


def _format(value: float, metric: int) -> str:
    """Success % with up to two decimals (89.75, 98.25, 100), tracking MSE with three."""
    return f"{value:.2f}".rstrip("0").rstrip(".") if metric == 0 else f"{value:.3f}"


def _theirs(method: Method, row: str, metric: int) -> str:
    if row not in method.paper:
        return "—"
    value = method.paper[row][metric]
    return f"{value:g}" if metric == 0 else f"{value:.2f}"


def markdown(table: dict, methods: Sequence[Method] = METHODS) -> str:
    """Table 1 in Markdown: rows gait x metric, per method our seeds (0 / 1) beside the paper's."""
    header = ["gait", "metric"] + [f"{m.title} {side}" for m in methods for side in ("ours", "paper")]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in ROWS:
        for metric, name in enumerate(("success %", "tracking MSE (m²/s²)")):
            cells = [f"**{row}**" if row == "total" else row, name]
            for m in methods:
                cells += [_ours(table[m.key]["rows"][row], metric), _theirs(m, row, metric)]
            lines.append("| " + " | ".join(cells) + " |")
    notes = []
    for m in methods:
        entry = table[m.key]
        if entry["seeds"]:
            notes.append(
                f"{m.title}: seeds {', '.join(map(str, entry['seeds']))}, {', '.join(map(str, entry['episodes']))} episodes per gait"
            )
        else:
            reason = "no implementation in this project" if not m.policy else f"`--run {m.key}` after training it"
            notes.append(f"{m.title}: {NOT_RUN} ({reason})")
    return "\n".join(lines) + "\n\nOurs: seed 0 / seed 1. " + "; ".join(notes) + ".\n"


def heat_table(table: dict, path: Path, methods: Sequence[Method] = METHODS) -> Path:
    """Two heat tables (success %, tracking MSE): rows gaits and total, columns method x (ours, paper).
    Ours is the mean over the seeds found; a method not yet run is a grey cell saying so."""
    columns = [(m, side) for m in methods for side in ("ours", "paper")]
    fig, axes = plt.subplots(2, 1, figsize=(1.3 * len(columns) + 2, 7.5))
    for metric, (ax, title, cmap) in enumerate(
        zip(axes, ("success %", "tracking MSE (m²/s²)"), ("RdYlGn", "RdYlGn_r"))
    ):
        grid = np.full((len(ROWS), len(columns)), np.nan)
        for j, (m, side) in enumerate(columns):
            for i, row in enumerate(ROWS):
                values = table[m.key]["rows"][row]
                if side == "ours" and values:
                    grid[i, j] = float(np.mean([v[metric] for v in values]))
                elif side == "paper" and row in m.paper:
                    grid[i, j] = m.paper[row][metric]
        limits = (50.0, 100.0) if metric == 0 else (0.0, 0.45)
        ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=limits[0], vmax=limits[1], aspect="auto")
        ax.set_facecolor("0.85")
        for i in range(len(ROWS)):
            for j, (_, side) in enumerate(columns):
                value = grid[i, j]
                text = (NOT_RUN if side == "ours" else "—") if math.isnan(value) else _format(value, metric)
                ax.text(j, i, text, ha="center", va="center", fontsize=7 if math.isnan(value) else 9)
        ax.set_xticks(range(len(columns)), [f"{m.title}\n{side}" for m, side in columns], fontsize=7)
        ax.set_yticks(range(len(ROWS)), ROWS)
        ax.set_title(title)
    fig.suptitle("Table 1: velocity tracking, 100 episodes per gait (ours: mean of the seeds found)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_method(method: Method, results: Path, policy: str | None, seeds: Sequence[int], episodes: int) -> None:
    """Evaluate ``method`` with ``dmloco evaluate`` for every seed, writing ``table1/<key>[_seedN].json``."""
    from dmloco_algos.cli import main

    policy = policy or method.policy
    if not policy:
        raise SystemExit(f"{method.title} has no implementation in this project; pass --policy to evaluate one")
    for seed in seeds:
        argv = ["evaluate", "--policy", policy, "--task", method.task, "--episodes", str(episodes)]
        argv += ["--seed", str(seed), "--json", str(result_path(results, method.key, seed))]
        argv += ["--split", "test"] if method.task == "language" else []
        status = main(argv)
        if status:
            raise SystemExit(f"dmloco {' '.join(argv)} failed with status {status}")


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.run:
        run_method(next(m for m in METHODS if m.key == args.run), args.results, args.policy, args.seeds, args.episodes)
    elif args.policy:
        raise SystemExit("--policy needs --run METHOD")
    table = assemble(args.results)
    text = markdown(table)
    out = args.results / "table1"
    print(text)
    print(f"wrote {atomic_write_text(out / 'table1.md', text)}")
    print(f"wrote {heat_table(table, out / 'table1.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
