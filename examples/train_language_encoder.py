"""Train the language goal encoder beside its ablations and write the report.

    python examples/train_language_encoder.py                # shipped model + ablations, writes the asset
    python examples/train_language_encoder.py --epochs 20 --out-path /tmp/enc.pt --ablations ''

``dmloco train-language`` trains one encoder; this script trains the shipped configuration and
the ablations (``--ablations``, default the paper's sentence-embedding MLP) with the same
function, and writes ``examples/results/language_encoder.{md,json}`` and the weights (default
``dmloco_algos/assets/language_encoder.pt``). Another corpus: write it with
``dmloco corpus --out DIR --seed S`` and pass ``--corpus-dir DIR``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

from dmloco_algos.common.config_cli import add_config_arguments, config_from_args  # noqa: E402
from dmloco_algos.common.manifest import is_shipped_path, record_artifact  # noqa: E402
from dmloco_algos.language import (  # noqa: E402
    CLASSES,
    PRETRAINED_PATH,
    EncoderConfig,
    EncoderTrainConfig,
    LanguageGoalEncoder,
    configure_cpu,
    train_language_encoder,
)
from dmloco_algos.language import FORMAT_VERSION as ENCODER_FORMAT_VERSION  # noqa: E402
from dmloco_gym.gaits import GAITS  # noqa: E402
from dmloco_gym.language import CORPUS_DIR  # noqa: E402

RESULTS_DIR = Path(__file__).resolve().parent / "results"
ABLATIONS: dict[str, tuple[str, dict]] = {
    "sentence": ("MiniLM sentence embedding + MLP (paper design)", {"readout": "sentence"}),
    "tokens_no_numbers": ("token readout, no number reader", {"use_numbers": False}),
}
"""Extra heads for comparison: report label and :class:`EncoderConfig` overrides."""
SHIPPED_LABEL = "token readout + number reader (shipped)"


@dataclass(frozen=True)
class Args:
    """What this script adds to :class:`EncoderTrainConfig` and the ``hidden``/``window`` of :class:`EncoderConfig`.

    :param corpus_dir: folder with {train,val,test}.jsonl and distractors_*.jsonl (``dmloco corpus``).
    :param out_path: where the trained encoder is saved.
    :param results_dir: where language_encoder.md and language_encoder.json go.
    :param ablations: comma-separated extra heads to train and report beside the shipped one:
        "sentence" (the paper's MLP on the pooled sentence embedding), "tokens_no_numbers" (token
        readout without the number reader); "" for none.
    :param threads: torch CPU threads.
    """

    corpus_dir: str = str(CORPUS_DIR)
    out_path: str = str(PRETRAINED_PATH)
    results_dir: str = str(RESULTS_DIR)
    ablations: str = "sentence"
    threads: int = 1


def parse_args() -> tuple[Args, EncoderTrainConfig, EncoderConfig]:
    """The script's arguments, the training settings and the shipped head's architecture, from the flags."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser, Args)
    add_config_arguments(parser, EncoderTrainConfig)
    add_config_arguments(parser, EncoderConfig, only=("hidden", "window"))
    namespace = parser.parse_args()
    return (
        config_from_args(Args, namespace),
        config_from_args(EncoderTrainConfig, namespace),
        config_from_args(EncoderConfig, namespace),
    )


def _percent(value: float) -> str:
    return f"{100 * value:.1f} %"


def _confusion_table(metrics: dict) -> list[str]:
    header = "| true \\ predicted | " + " | ".join(CLASSES) + " |"
    rule = "|---" * (len(CLASSES) + 1) + "|"
    rows = [f"| {name} | " + " | ".join(str(c) for c in row) + " |" for name, row in zip(CLASSES, metrics["confusion"])]
    return [header, rule, *rows]


def _summary_rows(name: str, metrics: dict) -> list[str]:
    rows = [
        f"| {name} | {split} | {m['n_instructions']} | {_percent(m['gait_accuracy'])} | {m['mae_vx']:.4f} | "
        f"{m['mae_vy']:.4f} | {m['mae_wz']:.4f} | {_percent(m['distractor_rejection'])} |"
        for split, m in ((s, metrics[s]) for s in ("val", "test"))
    ]
    for split in ("val", "test"):
        held = metrics[split].get("held_out_combo")
        if held:
            rows.append(
                f"| {name} | {split}, held-out combos only | {held['n']} | {_percent(held['gait_accuracy'])} | "
                f"{held['mae_vx']:.4f} | {held['mae_vy']:.4f} | {held['mae_wz']:.4f} | |"
            )
    return rows


def write_report(args: Args, training: EncoderTrainConfig, full: dict, ablations: dict[str, dict]) -> tuple[Path, Path]:
    """Write the Markdown and JSON results; return their paths."""
    results_dir = Path(args.results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    test = full["test"]
    bars = {
        "gait accuracy >= 98 %": test["gait_accuracy"] >= 0.98,
        "MAE vx <= 0.05 m/s": test["mae_vx"] <= 0.05,
        "MAE vy <= 0.05 m/s": test["mae_vy"] <= 0.05,
        "MAE wz <= 0.05 rad/s": test["mae_wz"] <= 0.05,
    }
    lines = [
        "# Language goal encoder",
        "",
        "Generated by `python examples/train_language_encoder.py` "
        f"(seed {training.seed}, {training.epochs} epochs, {full['n_parameters']} head parameters, "
        f"{full['train_seconds']:.0f} s of head training on {args.threads} CPU thread(s)). Corpus: "
        "`dmloco_gym/language/data` (test and val use sentence frames and number/unit pairings never "
        "seen in training). MAE is over all instructions of the split, in m/s and rad/s; a not "
        "recognized instruction counts with the STOP goal's zero velocity and as class `none`.",
        "",
        "| model | split | instructions | gait accuracy | MAE vx | MAE vy | MAE wz | distractors rejected |",
        "|---|---|---|---|---|---|---|---|",
        *_summary_rows(SHIPPED_LABEL, full),
    ]
    for name, metrics in ablations.items():
        lines += _summary_rows(ABLATIONS[name][0], metrics)
    lines += [
        "",
        "Bars on the test split: " + ", ".join(f"{k}: {'met' if ok else 'NOT met'}" for k, ok in bars.items()),
        "",
    ]
    for split in ("val", "test"):
        lines += [
            f"## Confusion matrix, {split} (instructions and distractors)",
            "",
            *_confusion_table(full[split]),
            "",
        ]
    markdown = results_dir / "language_encoder.md"
    markdown.write_text("\n".join(lines), encoding="utf-8")
    payload = {
        "args": {**dataclasses.asdict(args), **dataclasses.asdict(training)},
        "gaits": list(GAITS),
        "full": {k: v for k, v in full.items() if k != "history"},
        "ablations": {name: {k: v for k, v in m.items() if k != "history"} for name, m in ablations.items()},
        "bars_met": bars,
    }
    json_path = results_dir / "language_encoder.json"
    json_path.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    return markdown, json_path


def record_shipped_encoder(args: Args, training: EncoderTrainConfig, shipped: EncoderConfig, full: dict) -> dict | None:
    """Record the trained encoder in the artifact manifest when it was written into the package assets."""
    if not is_shipped_path(args.out_path):
        return None
    return record_artifact(
        "language-encoder",
        args.out_path,
        kind="dmloco-language-encoder",
        steps=None,
        wall_time_s=full["train_seconds"],
        command="python examples/train_language_encoder.py",
        ship_command=f"dmloco train-language --out {os.path.relpath(args.out_path)}",
        format_version=ENCODER_FORMAT_VERSION,
        epochs=training.epochs,
        source="examples/results/language_encoder.json (args); wall_time_s is the shipped head's training time",
        config={
            **dataclasses.asdict(training),
            "hidden": shipped.hidden,
            "window": shipped.window,
            "ablations": args.ablations,
            "threads": args.threads,
        },
        evaluation={split: {k: v for k, v in full[split].items() if k != "confusion"} for split in ("val", "test")},
    )


def main() -> None:
    args, training, shipped = parse_args()
    configure_cpu(args.threads)
    common = {"corpus_dir": args.corpus_dir, "training": training, "progress": True}
    full = train_language_encoder(out_path=args.out_path, config=shipped, **common)
    ablations = {}
    for name in filter(None, (a.strip() for a in args.ablations.split(","))):
        if name not in ABLATIONS:
            raise ValueError(f"unknown ablation {name!r}; expected some of {list(ABLATIONS)}")
        config = dataclasses.replace(shipped, **ABLATIONS[name][1])
        ablations[name] = train_language_encoder(config=config, **common)
    markdown, json_path = write_report(args, training, full, ablations)
    record_shipped_encoder(args, training, shipped, full)
    print(markdown.read_text(encoding="utf-8"))
    print(f"wrote {args.out_path}, {markdown}, {json_path}")
    encoder = LanguageGoalEncoder.load(args.out_path)
    for text in ("trot forward at 0.5 m/s", "pronk in place", "bound backwards slowly", "make me a sandwich"):
        result = encoder.interpret(text)
        print(f"{text!r:32} -> {result.gait:5} {result.recognized!s:5} {result.goal[:3].round(3)} ({result.reason})")


if __name__ == "__main__":
    main()
