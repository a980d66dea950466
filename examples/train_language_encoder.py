"""Train the language goal encoder and report it on the val and test splits.

    python examples/train_language_encoder.py                # full model, writes the asset
    python examples/train_language_encoder.py --epochs 20 --out-path /tmp/enc.pt --ablations ''

Writes ``examples/results/language_encoder.{md,json}`` and the weights (default
``dmloco_algos/assets/language_encoder.pt``). ``--ablations`` trains extra heads
for comparison (default: the paper's sentence-embedding MLP) and reports them beside.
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

import torch  # noqa: E402

from dmloco_algos.language.encoder import (  # noqa: E402
    CLASSES,
    PRETRAINED_PATH,
    EncoderConfig,
    LanguageGoalEncoder,
    train_language_encoder,
)
from dmloco_gym.gaits import GAITS  # noqa: E402
from dmloco_gym.language.corpus import DATASET_DIR, write_corpus  # noqa: E402

RESULTS_DIR = Path(__file__).resolve().parent / "results"
ABLATIONS: dict[str, tuple[str, dict]] = {
    "sentence": ("MiniLM sentence embedding + MLP (paper design)", {"readout": "sentence"}),
    "tokens_no_numbers": ("token readout, no number reader", {"use_numbers": False}),
}
"""Extra heads for comparison: report label and :class:`EncoderConfig` overrides."""
SHIPPED_LABEL = "token readout + number reader (shipped)"


@dataclass
class Args:
    corpus_dir: str = str(DATASET_DIR)
    """folder with {train,val,test}.jsonl and distractors_*.jsonl"""
    regenerate_corpus: bool = False
    """rewrite the corpus in corpus_dir from corpus_seed before training"""
    corpus_seed: int = 0
    """seed of the corpus generator (only with --regenerate-corpus)"""
    out_path: str = str(PRETRAINED_PATH)
    """where the trained encoder is saved"""
    results_dir: str = str(RESULTS_DIR)
    """where language_encoder.md and language_encoder.json go"""
    seed: int = 0
    """seed of initialisation and minibatch order"""
    epochs: int = 75
    """passes over the train split (4,800 instructions and 1,200 distractors)"""
    batch_size: int = 128
    """minibatch size"""
    learning_rate: float = 2e-3
    """Adam step size"""
    weight_decay: float = 1e-4
    """Adam L2 penalty"""
    velocity_weight: float = 10.0
    """weight of the velocity MSE in the alignment loss"""
    gait_weight: float = 1.0
    """weight of the gait cross-entropy in the alignment loss"""
    hidden: int = EncoderConfig.hidden
    """hidden width of the MLPs"""
    window: int = EncoderConfig.window
    """word pieces either side seen by each layer of the window MLP"""
    ablations: str = "sentence"
    """comma-separated extra heads to train and report beside the shipped one: "sentence" (the
    paper's MLP on the pooled sentence embedding), "tokens_no_numbers" (token readout without
    the number reader); "" for none"""
    threads: int = 1
    """torch CPU threads"""


def parse_args() -> Args:
    """Command-line flags from the fields of :class:`Args` (``--epochs 50``, ``--no-regenerate-corpus``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type in (bool, "bool"):
            parser.add_argument(flag, default=f.default, action=argparse.BooleanOptionalAction)
        else:
            kind = {"int": int, "float": float, "str": str}[f.type if isinstance(f.type, str) else f.type.__name__]
            parser.add_argument(flag, type=kind, default=f.default, help=f"default: {f.default}")
    return Args(**vars(parser.parse_args()))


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


def write_report(args: Args, full: dict, ablations: dict[str, dict]) -> tuple[Path, Path]:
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
        f"(seed {args.seed}, {args.epochs} epochs, {full['n_parameters']} head parameters, "
        f"{full['train_seconds']:.0f} s of head training on {args.threads} CPU thread(s)). Corpus: "
        "`datasets/instructions` (test and val use sentence frames and number/unit pairings never "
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
        "args": dataclasses.asdict(args),
        "gaits": list(GAITS),
        "full": {k: v for k, v in full.items() if k != "history"},
        "ablations": {name: {k: v for k, v in m.items() if k != "history"} for name, m in ablations.items()},
        "bars_met": bars,
    }
    json_path = results_dir / "language_encoder.json"
    json_path.write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    return markdown, json_path


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # subnormal gradients late in training slow CPU epochs ~3x
    if args.regenerate_corpus:
        write_corpus(args.corpus_dir, seed=args.corpus_seed)
    training = dict(
        corpus_dir=args.corpus_dir, seed=args.seed, epochs=args.epochs, batch_size=args.batch_size,
        learning_rate=args.learning_rate, weight_decay=args.weight_decay,
        velocity_weight=args.velocity_weight, gait_weight=args.gait_weight, progress=True,
    )  # fmt: skip
    full = train_language_encoder(
        out_path=args.out_path, config=EncoderConfig(hidden=args.hidden, window=args.window), **training
    )
    ablations = {}
    for name in filter(None, (a.strip() for a in args.ablations.split(","))):
        if name not in ABLATIONS:
            raise ValueError(f"unknown ablation {name!r}; expected some of {list(ABLATIONS)}")
        config = EncoderConfig(hidden=args.hidden, window=args.window, **ABLATIONS[name][1])
        ablations[name] = train_language_encoder(out_path=None, config=config, **training)
    markdown, json_path = write_report(args, full, ablations)
    print(markdown.read_text(encoding="utf-8"))
    print(f"wrote {args.out_path}, {markdown}, {json_path}")
    encoder = LanguageGoalEncoder.load(args.out_path)
    for text in ("trot forward at 0.5 m/s", "pronk in place", "bound backwards slowly", "make me a sandwich"):
        result = encoder.interpret(text)
        print(f"{text!r:32} -> {result.gait:5} {result.recognized!s:5} {result.goal[:3].round(3)} ({result.reason})")


if __name__ == "__main__":
    main()
