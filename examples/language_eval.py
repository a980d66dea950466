"""The shipped language encoder on hand-written instructions by category, on flagged cases, and on the test split.

    python examples/language_eval.py

Reads ``datasets/instructions/handwritten.tsv`` (instructions written by hand, by category, not by
the corpus generator) and ``datasets/instructions/flagged.tsv`` (out-of-range, contradictory,
non-finite and unknown-gait instructions), runs the shipped encoder on them with the rules of
``dmloco_gym.language.reading`` (v2) and without them (v1: raw text, the network's own speeds),
and also scores the generated test split both ways. The rules were developed against those two
files, so ``heldout.tsv`` and ``heldout_flagged.tsv`` (same formats, written afterwards by someone
who had not seen the rules) are scored and reported separately. The reader was later fixed for the
generic bugs the held-out set revealed, so its figures are reported next to the untuned ones
measured before those fixes (:data:`HELDOUT_PRE_FIX`). Two later pairs written by someone else
(:data:`LATER_SETS`) follow: ``heldout2`` (the reader since fixed for what it showed; its untuned
figures in :data:`HELDOUT2_PRE_FIX`) and ``heldout3`` (untuned). It times one
decode per instruction on one thread, v1 and v2 interleaved (median and p90). Writes
``examples/results/language_eval.md`` and ``examples/results/language_eval.json``.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from dmloco_algos.language import STOP_GOAL, LanguageGoal, LanguageGoalEncoder  # noqa: E402
from dmloco_gym.language import CATEGORIES, load_corpus  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HANDWRITTEN = ROOT / "datasets" / "instructions" / "handwritten.tsv"
FLAGGED = ROOT / "datasets" / "instructions" / "flagged.tsv"
HELDOUT = ROOT / "datasets" / "instructions" / "heldout.tsv"
HELDOUT_FLAGGED = ROOT / "datasets" / "instructions" / "heldout_flagged.tsv"
HELDOUT_LABEL = "held-out (written after the rules were frozen; the reader since fixed for bugs it revealed)"


@dataclass(frozen=True)
class LaterSet:
    """A held-out pair of files written later by someone else, and how it was used.

    :param pre_fix: its first (untuned) v2/v1 scores and v2 flag counts, when the reader was since
        fixed for what it revealed; ``None`` while it is untuned.
    :param first: its first scoring, when the encoder or the reader changed since for reasons of
        their own (not for what this set showed): ``(label, scores)`` in the ``pre_fix`` layout.
    """

    stem: str
    label: str
    intro: str
    pre_fix: dict | None = None
    first: tuple[str, dict] | None = None


HELDOUT2_PRE_FIX = {
    "v2": {"n": 240, "gait_accuracy": 229 / 240, "fully_right": 226 / 240, "mae_vx": 0.007, "mae_vy": 0.001,
           "mae_wz": 0.005},
    "v1": {"n": 240, "gait_accuracy": 200 / 240, "fully_right": 129 / 240, "mae_vx": 0.092, "mae_vy": 0.035,
           "mae_wz": 0.030},
    "flagged_v2": {"clamped": (15, 15), "contradiction": (14, 15), "non_finite": (15, 15), "unknown_gait": (11, 15)},
}  # fmt: skip
"""The second held-out set's first scoring (untuned, commit 587016d), before the reader was fixed for the
failure kinds it showed (leg-group descriptions, ``not X but Y``, English words taken for typos, several
bare numbers, the sign of far out-of-range turns, unknown gaits named with ``gait``)."""
HELDOUT3_FIRST = {
    "v2": {"n": 240, "gait_accuracy": 236 / 240, "fully_right": 228 / 240, "mae_vx": 0.008552, "mae_vy": 0.012076,
           "mae_wz": 0.000005},
    "v1": {"n": 240, "gait_accuracy": 202 / 240, "fully_right": 125 / 240, "mae_vx": 0.079144, "mae_vy": 0.048190,
           "mae_wz": 0.027996},
    "flagged_v2": {"clamped": (15, 15), "contradiction": (15, 15), "non_finite": (15, 15), "unknown_gait": (13, 15)},
}  # fmt: skip
"""The third held-out set's first scoring (commit c61337f: the encoder trained on the corpus before its
categories, the reader of e187202). The encoder was retrained since on the corpus with categories, and the
reader changed for failures of the generated test split; nothing was changed for what this set showed."""
LATER_SETS: tuple[LaterSet, ...] = (
    LaterSet(
        "heldout2",
        "second held-out set (written by someone else; the reader since fixed for what it showed)",
        "written by someone who read neither the rules nor the earlier sets. The reader was then fixed for the "
        "failure kinds it showed, so the figures below are tuned on it; its untuned figures are the last row.",
        HELDOUT2_PRE_FIX,
    ),
    LaterSet(
        "heldout3",
        "third held-out set (written by someone else after the last fix; untuned)",
        "written by someone who read neither the rules, the earlier sets nor the corpus, after the fixes for the "
        "second set were committed (e187202); first scored after that commit and not used to change the reader: "
        "these are untuned figures.",
        first=("first scoring (encoder before the corpus categories, reader of e187202)", HELDOUT3_FIRST),
    ),
)
"""The later held-out sets, in the order written."""
HELDOUT_PRE_FIX = {
    "heldout": {
        "v2": {"n": 251, "gait_accuracy": 243 / 251, "fully_right": 241 / 251, "mae_vx": 0.004195, "mae_vy": 0.003187,
               "mae_wz": 0.001535},
        "v1": {"n": 251, "gait_accuracy": 216 / 251, "fully_right": 125 / 251, "mae_vx": 0.067619, "mae_vy": 0.038390,
               "mae_wz": 0.022465},
    },
    "heldout_flagged_v2": {"clamped": (18, 18), "contradiction": (17, 17), "non_finite": (11, 12),
                           "unknown_gait": (8, 15)},
}  # fmt: skip
"""The held-out figures before the reader was fixed for the bugs they revealed (the untuned measurement):
this script's first run on the held-out sets, shipped encoder, before the issue-15 fixes of
``dmloco_gym.language.reading`` and ``units`` (unknown units, ``, no X``, correction phrasings, foot names in
leg patterns, ``∞``, unknown-gait spellings). ``heldout_flagged_v2``: (with the expected flag, n) per flag."""
OUT_MD = ROOT / "examples" / "results" / "language_eval.md"
OUT_JSON = ROOT / "examples" / "results" / "language_eval.json"
TOLERANCE = 0.05
"""Fully right = gait right and every axis within this (m/s, rad/s) of the expected goal."""
TIMING_REPEATS = 3


@dataclass
class HeldOut:
    """The held-out sets and what v2 and v1 decoded for them (``results``, ``flagged``: by version)."""

    cases: list
    flagged_rows: list[list[str]]
    results: dict[str, list] | None = None
    flagged: dict[str, list] | None = None


@dataclass
class ScoredHeldOut(HeldOut):
    """A held-out pair of files, decoded and scored (``scores``, ``flag_scores``: by version)."""

    scores: dict | None = None
    flag_scores: dict | None = None


def score_held_out(encoder: LanguageGoalEncoder, path: Path, flagged_path: Path) -> ScoredHeldOut:
    """Decode and score a held-out instruction file and its flagged file, v2 and v1."""
    held = ScoredHeldOut(load_cases(path), read_tsv(flagged_path))
    held.scores, held.results = score_cases(encoder, held.cases)
    texts = [text for _, text in held.flagged_rows]
    held.flagged = {"v2": encoder.interpret_batch(texts), "v1": v1_results(encoder, texts)}
    held.flag_scores = {version: score_flagged(r, held.flagged_rows) for version, r in held.flagged.items()}
    return held


@dataclass(frozen=True)
class Case:
    """One hand-written instruction and the goal it means."""

    category: str
    text: str
    gait: str
    velocity: tuple[float, float, float]


def read_tsv(path: Path) -> list[list[str]]:
    """Rows of a tab-separated file, without ``#`` comment lines."""
    lines = path.read_text(encoding="utf-8").splitlines()
    return [line.split("\t") for line in lines if line.strip() and not line.startswith("#")]


def load_cases(path: Path = HANDWRITTEN) -> list[Case]:
    """A hand-written set: ``category, instruction, gait, vx, vy, wz`` rows."""
    return [Case(c, t, g, (float(x), float(y), float(w))) for c, t, g, x, y, w in read_tsv(path)]


def v1_results(encoder: LanguageGoalEncoder, texts: list[str]) -> list:
    """Decisions without the rules: raw text, the network's speeds clipped (the shipped v1 behaviour)."""
    logits, velocity = encoder.predict(encoder.featurizer(texts))
    return [_v1_decide(encoder, lg, v) for lg, v in zip(logits, velocity)]


def _v1_decide(encoder: LanguageGoalEncoder, logits: np.ndarray, velocity: np.ndarray) -> LanguageGoal:
    """One v1 decision; a non-finite network output (v1 on "vx=inf") raises in ``make_goal``, scored as a miss."""
    try:
        return encoder.decide(logits, velocity)
    except ValueError as error:
        return LanguageGoal(STOP_GOAL.copy(), "trot", False, f"v1 raised ValueError: {error}")


def score(results: list, gaits: list[str], velocity: np.ndarray) -> dict[str, float]:
    """Gait accuracy, share fully right and MAE per axis."""
    decoded = np.stack([r.goal[:3] for r in results])
    gait_ok = np.array([r.recognized and r.gait == g for r, g in zip(results, gaits)])
    error = np.abs(decoded - velocity)
    right = gait_ok & np.all(error <= TOLERANCE + 1e-9, axis=1)
    return {
        "n": len(results),
        "gait_accuracy": float(gait_ok.mean()),
        "fully_right": float(right.mean()),
        "mae_vx": float(error[:, 0].mean()),
        "mae_vy": float(error[:, 1].mean()),
        "mae_wz": float(error[:, 2].mean()),
        "right": right.tolist(),
    }


def score_test_categories(test: list, decoded: list) -> dict[str, dict]:
    """Scores of the generated test split per :data:`~dmloco_gym.language.CATEGORIES` (``plain``: none)."""
    scores = {}
    for category in ("plain", *CATEGORIES):
        index = [i for i, row in enumerate(test) if category in (row.categories or ("plain",))]
        velocity = np.array([(test[i].vx, test[i].vy, test[i].wz) for i in index]).reshape(-1, 3)
        scores[category] = score([decoded[i] for i in index], [test[i].gait for i in index], velocity)
    return scores


def score_cases(encoder: LanguageGoalEncoder, cases: list[Case]) -> tuple[dict, dict[str, list]]:
    """v2 and v1 scores of ``cases``, overall and per category, and the decoded results of each."""
    texts, gaits = [c.text for c in cases], [c.gait for c in cases]
    velocity = np.array([c.velocity for c in cases])
    results = {"v2": encoder.interpret_batch(texts), "v1": v1_results(encoder, texts)}
    categories = list(dict.fromkeys(c.category for c in cases))
    report = {}
    for version, decoded in results.items():
        by_category = {}
        for category in categories:
            index = [i for i, c in enumerate(cases) if c.category == category]
            by_category[category] = score([decoded[i] for i in index], [gaits[i] for i in index], velocity[index])
        report[version] = {"all": score(decoded, gaits, velocity), "categories": by_category}
    return report, results


def score_flagged(results: list, rows: list[list[str]]) -> dict[str, dict[str, int]]:
    """Per expected flag: how many cases, how many flagged at all, how many with that flag."""
    report = {}
    for kind in dict.fromkeys(flag for flag, _ in rows):
        hits = [r for (flag, _), r in zip(rows, results) if flag == kind]
        report[kind] = {
            "n": len(hits),
            "flagged": sum(r.flagged for r in hits),
            "flag_matches": sum(kind in r.flags for r in hits),
        }
    return report


def decode_times(encoder: LanguageGoalEncoder, texts: list[str]) -> dict[str, dict[str, float]]:
    """Time of decoding one instruction, milliseconds, on one thread, for v2 (:meth:`interpret`, MiniLM in the
    encoder's backend and in PyTorch) and v1 (the network alone), interleaved per text so all see the same load: median and p90 of the wall time, and of
    the calling thread's CPU time (``time.thread_time``; less sensitive to other jobs on the machine)."""
    from dmloco_algos.language.features import MiniLMFeaturizer

    in_torch = LanguageGoalEncoder(encoder.head, MiniLMFeaturizer(encoder.config.max_quantities, backend="torch"))
    decoders = {
        f"v2 (MiniLM in {encoder.featurizer.backend})": encoder.interpret,
        "v2 (MiniLM in torch)": in_torch.interpret,
        "v1 (network alone)": lambda text: v1_results(encoder, [text])[0],
    }
    for text in texts[:10]:
        for decode in decoders.values():
            decode(text)  # warm-up: pint's registry, MiniLM's first pass
    wall: dict[str, list[float]] = {version: [] for version in decoders}
    cpu: dict[str, list[float]] = {version: [] for version in decoders}
    for _ in range(TIMING_REPEATS):
        for text in texts:
            for version, decode in decoders.items():
                start, start_cpu = time.perf_counter(), time.thread_time()
                decode(text)
                wall[version].append(1000 * (time.perf_counter() - start))
                cpu[version].append(1000 * (time.thread_time() - start_cpu))
    return {
        version: {
            "n": len(wall[version]),
            "median": statistics.median(wall[version]),
            "p90": float(np.percentile(wall[version], 90)),
            "cpu_median": statistics.median(cpu[version]),
            "cpu_p90": float(np.percentile(cpu[version], 90)),
        }
        for version in decoders
    }


def _row(name: str, m: dict) -> str:
    return (
        f"| {name} | {m['n']} | {100 * m['gait_accuracy']:.1f} | {100 * m['fully_right']:.1f} | "
        f"{m['mae_vx']:.3f} / {m['mae_vy']:.3f} / {m['mae_wz']:.3f} |"
    )


def main() -> None:
    torch.set_num_threads(1)
    encoder = LanguageGoalEncoder.pretrained()
    cases = load_cases()
    report: dict = {"test_split": {}, "test_split_categories": {}}
    report["handwritten"], results = score_cases(encoder, cases)
    categories = list(dict.fromkeys(c.category for c in cases))
    flagged_rows = read_tsv(FLAGGED)
    flagged = encoder.interpret_batch([text for _, text in flagged_rows])
    report["flagged"] = score_flagged(flagged, flagged_rows)

    heldout = score_held_out(encoder, HELDOUT, HELDOUT_FLAGGED)
    report["heldout"], report["heldout_flagged"] = heldout.scores, heldout.flag_scores
    later, folder = {}, HELDOUT.parent
    for entry in LATER_SETS:
        later[entry.stem] = score_held_out(encoder, folder / f"{entry.stem}.tsv", folder / f"{entry.stem}_flagged.tsv")
        report[entry.stem], report[f"{entry.stem}_flagged"] = later[entry.stem].scores, later[entry.stem].flag_scores

    test = load_corpus()["test"]
    test_velocity = np.array([(i.vx, i.vy, i.wz) for i in test])
    test_texts, test_gaits = [i.text for i in test], [i.gait for i in test]
    for version, decoded in (("v2", encoder.interpret_batch(test_texts)), ("v1", v1_results(encoder, test_texts))):
        report["test_split"][version] = score(decoded, test_gaits, test_velocity)
        report["test_split_categories"][version] = score_test_categories(test, decoded)
    report["decode_time_ms"] = decode_times(encoder, [c.text for c in cases + heldout.cases])
    report["decode_ms_one_thread"] = next(iter(report["decode_time_ms"].values()))["median"]
    report["heldout_pre_fix"] = HELDOUT_PRE_FIX
    report["heldout2_pre_fix"] = HELDOUT2_PRE_FIX
    write_report(report, cases, results["v2"], categories, flagged_rows, flagged, heldout, later)


def _failures(cases: list[Case], decoded: list, right: list[bool]) -> list[str]:
    """Table rows for the instructions that are not fully right."""
    rows = []
    for case, result, ok in zip(cases, decoded, right):
        if not ok:
            shown = result.gait if result.recognized else f"not recognized ({result.reason})"
            got = ", ".join(f"{v:.2f}" for v in result.goal[:3])
            want = ", ".join(f"{v:g}" for v in case.velocity)
            rows.append(f"| {case.category} | {case.text} | {case.gait}, ({want}) | {shown}, ({got}) |")
    return rows


def _missed_flags(rows: list[list[str]], results: list, title: str) -> list[str]:
    """A section listing the flagged cases decoded without their expected flag (empty when none)."""
    missed = [(f, t, r) for (f, t), r in zip(rows, results) if f not in r.flags]
    if not missed:
        return []
    lines = ["", f"## {title}", "", "| expected | instruction | result |", "|---|---|---|"]
    return lines + [f"| {f} | {t} | {r.gait}, {r.reason}, flags {list(r.flags)} |" for f, t, r in missed]


def _flag_total(by_kind: dict[str, dict[str, int]]) -> dict[str, int]:
    return {key: sum(m[key] for m in by_kind.values()) for key in ("n", "flagged", "flag_matches")}


def _both_row(name: str, v2: dict, v1: dict) -> str:
    """One row of the held-out table: v2's gait, fully right and MAE, then v1's."""

    def cells(m: dict) -> str:
        mae = f"{m['mae_vx']:.3f} / {m['mae_vy']:.3f} / {m['mae_wz']:.3f}"
        return f"{100 * m['gait_accuracy']:.1f} | {100 * m['fully_right']:.1f} | {mae}"

    return f"| {name} | {v2['n']} | {cells(v2)} | {cells(v1)} |"


def heldout_lines(report: dict, heldout: HeldOut) -> list[str]:
    """The held-out sections: per-category table (v2 and v1), flagged table (v2 and v1), what v2 gets wrong."""
    scores, categories = report["heldout"], list(report["heldout"]["v2"]["categories"])
    lines = [
        f"## Hand-written set, {HELDOUT_LABEL}",
        "",
        f"`datasets/instructions/heldout.tsv`, {len(heldout.cases)} instructions, same format and conventions as "
        "`handwritten.tsv`; written after the rules of `dmloco_gym.language.reading` were frozen, by someone who "
        "had not read them or the first set. **The figures below are after fixing the bugs this held-out set "
        "revealed** (unknown units read as m/s, `, no X` negation, correction phrasings, foot names inside leg "
        "patterns, `∞`, unknown-gait spellings and gait-like verbs), so the set is no longer fully untuned. The "
        "untuned figure is the one measured before those fixes, in the last row (and "
        "`HELDOUT_PRE_FIX` in `examples/language_eval.py`).",
        "",
        "| category | n | v2 gait % | v2 fully right % | v2 MAE vx / vy / wz | v1 gait % | v1 fully right % "
        "| v1 MAE vx / vy / wz |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [_both_row(c, scores["v2"]["categories"][c], scores["v1"]["categories"][c]) for c in categories]
    pre_fix = HELDOUT_PRE_FIX["heldout"]
    lines += [_both_row("**all, after the fixes**", scores["v2"]["all"], scores["v1"]["all"])]
    lines += [_both_row("all, before the fixes (untuned)", pre_fix["v2"], pre_fix["v1"]), ""]
    flags = report["heldout_flagged"]
    lines += [
        f"## Flagged cases, {HELDOUT_LABEL}",
        "",
        f"`datasets/instructions/heldout_flagged.tsv`, {len(heldout.flagged_rows)} cases. v1 has no rules and so "
        "never flags.",
        "",
        "| expected flag | n | v2 flagged | v2 with that flag | v1 flagged | v1 with that flag |",
        "|---|---|---|---|---|---|",
    ]
    for kind, m in (*flags["v2"].items(), ("**all**", _flag_total(flags["v2"]))):
        m1 = flags["v1"][kind] if kind in flags["v1"] else _flag_total(flags["v1"])
        lines.append(f"| {kind} | {m['n']} | {m['flagged']} | {m['flag_matches']} | {m1['flagged']} | "
                     f"{m1['flag_matches']} |")  # fmt: skip
    before = HELDOUT_PRE_FIX["heldout_flagged_v2"]
    hits, total = sum(h for h, _ in before.values()), sum(n for _, n in before.values())
    lines += ["", f"Before the fixes (untuned), v2 flagged {hits}/{total} with the expected flag: "
              + ", ".join(f"{kind} {h}/{n}" for kind, (h, n) in before.items()) + "."]  # fmt: skip
    lines += ["", "## Held-out instructions v2 gets wrong", "", "| category | instruction | expected | decoded |"]
    lines += ["|---|---|---|---|", *_failures(heldout.cases, heldout.results["v2"], scores["v2"]["all"]["right"])]
    lines += _missed_flags(
        heldout.flagged_rows, heldout.flagged["v2"], "Held-out flagged cases without their flag (v2)"
    )
    return lines + [""]


def later_lines(later: LaterSet, scored: ScoredHeldOut, ordinal: str) -> list[str]:
    """A later held-out set's sections: per-category table (v2 and v1), flagged table, what v2 gets wrong."""
    categories = list(scored.scores["v2"]["categories"])
    lines = [
        f"## Hand-written set, {later.label}",
        "",
        f"`datasets/instructions/{later.stem}.tsv`, {len(scored.cases)} instructions in the same 10 categories and "
        f"conventions, {later.intro}",
        "",
        "| category | n | v2 gait % | v2 fully right % | v2 MAE vx / vy / wz | v1 gait % | v1 fully right % "
        "| v1 MAE vx / vy / wz |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        _both_row(c, scored.scores["v2"]["categories"][c], scored.scores["v1"]["categories"][c]) for c in categories
    ]
    lines += [_both_row("**all**", scored.scores["v2"]["all"], scored.scores["v1"]["all"])]
    if later.pre_fix:
        lines += [_both_row("all, before the fixes (untuned)", later.pre_fix["v2"], later.pre_fix["v1"])]
    if later.first:
        lines += [_both_row(f"all, {later.first[0]}", later.first[1]["v2"], later.first[1]["v1"])]
    lines += [
        "",
        f"## Flagged cases, {later.label}",
        "",
        f"`datasets/instructions/{later.stem}_flagged.tsv`, {len(scored.flagged_rows)} cases.",
        "",
        "| expected flag | n | v2 flagged | v2 with that flag |",
        "|---|---|---|---|",
    ]
    for kind, m in (*scored.flag_scores["v2"].items(), ("**all**", _flag_total(scored.flag_scores["v2"]))):
        lines.append(f"| {kind} | {m['n']} | {m['flagged']} | {m['flag_matches']} |")
    earlier = [("Before the fixes (untuned)", later.pre_fix)] if later.pre_fix else []
    earlier += [(f"At its {later.first[0]}", later.first[1])] if later.first else []
    for label, scores in earlier:
        before = scores["flagged_v2"]
        hits, total = sum(h for h, _ in before.values()), sum(n for _, n in before.values())
        lines += ["", f"{label}, v2 flagged {hits}/{total} with the expected flag: "
                  + ", ".join(f"{kind} {h}/{n}" for kind, (h, n) in before.items()) + "."]  # fmt: skip
    lines += [
        "",
        f"## {ordinal} held-out instructions v2 gets wrong",
        "",
        "| category | instruction | expected | decoded |",
    ]
    lines += [
        "|---|---|---|---|",
        *_failures(scored.cases, scored.results["v2"], scored.scores["v2"]["all"]["right"]),
    ]
    lines += _missed_flags(
        scored.flagged_rows, scored.flagged["v2"], f"{ordinal} held-out flagged cases without their flag (v2)"
    )
    return lines + [""]


def write_report(
    report: dict,
    cases: list[Case],
    decoded: list,
    categories: list[str],
    flagged_rows,
    flagged,
    heldout: HeldOut,
    later: dict[str, ScoredHeldOut],
) -> None:
    """The Markdown tables and the JSON."""
    hand = report["handwritten"]
    lines = [
        "# Language encoder v2: hand-written and held-out instructions, flagged cases, test split",
        "",
        "Generated by `python examples/language_eval.py` with the shipped encoder "
        "(`dmloco_algos/assets/language_encoder.pt`). v2 = the rules of `dmloco_gym.language.reading` around "
        "the network (what `LanguageGoalEncoder.interpret` does); v1 = the network alone on the raw text, "
        f"its speeds clipped. Fully right = gait right and every axis within {TOLERANCE} of the expected goal.",
        "",
        f"## Hand-written set (`datasets/instructions/handwritten.tsv`, {len(cases)} instructions)",
        "",
        "The rules were developed while looking at this set's failures, so its v2 figures are tuned on it; "
        "the held-out sections below are the later check (untuned before the fixes it led to; see there).",
        "",
        "| category | n | gait % | fully right % | MAE vx / vy / wz |",
        "|---|---|---|---|---|",
    ]
    lines += [_row(c, hand["v2"]["categories"][c]) for c in categories]
    lines += [_row("**all, v2**", hand["v2"]["all"]), _row("all, v1 (network alone)", hand["v1"]["all"]), ""]
    lines += ["v1 per category (fully right %): " + ", ".join(
        f"{c} {100 * hand['v1']['categories'][c]['fully_right']:.0f}" for c in categories) + ".", ""]  # fmt: skip
    lines += [
        "## Flagged cases (`datasets/instructions/flagged.tsv`)",
        "",
        "| expected flag | n | flagged | with that flag |",
    ]
    lines += ["|---|---|---|---|"]
    for kind, m in (*report["flagged"].items(), ("**all**", _flag_total(report["flagged"]))):
        lines.append(f"| {kind} | {m['n']} | {m['flagged']} | {m['flag_matches']} |")
    lines.append("")
    lines += heldout_lines(report, heldout)
    for entry, ordinal in zip(LATER_SETS, ("Second", "Third")):
        lines += later_lines(entry, later[entry.stem], ordinal)
    split, timing = report["test_split"], report["decode_time_ms"]
    lines += ["## Generated test split (`dmloco_gym/language/data/test.jsonl`)", "",
              "| decoding | n | gait % | fully right % | MAE vx / vy / wz |", "|---|---|---|---|---|",
              _row("v2", split["v2"]), _row("v1", split["v1"]), "",
              "By category (`Instruction.categories`; an instruction may be in several, `plain` is in none):", "",
              "| category | n | v2 gait % | v2 fully right % | v2 MAE vx / vy / wz | v1 gait % | v1 fully right % | "
              "v1 MAE vx / vy / wz |", "|---|---|---|---|---|---|---|---|",
              *(_both_row(c, m, report["test_split_categories"]["v1"][c])
                for c, m in report["test_split_categories"]["v2"].items()), "",
              "## Decode time", "",
              f"One instruction per call on one thread (`torch.set_num_threads(1)`), over the hand-written and "
              f"held-out sets, {TIMING_REPEATS} passes, the decoders interleaved per instruction so all see the same "
              f"machine load ({os.cpu_count()} CPUs here).", "",
              "| decoding | calls | wall median ms | wall p90 ms | CPU median ms | CPU p90 ms |",
              "|---|---|---|---|---|---|",
              *(f"| {v} | {t['n']} | {t['median']:.1f} | {t['p90']:.1f} | {t['cpu_median']:.1f} | "
                f"{t['cpu_p90']:.1f} |" for v, t in timing.items()), "",
              f"Load average when it ended: {', '.join(f'{x:.1f}' for x in os.getloadavg())} (1, 5, 15 min).",
              ""]  # fmt: skip
    lines += ["## Hand-written instructions v2 gets wrong", "", "| category | instruction | expected | decoded |"]
    lines += ["|---|---|---|---|", *_failures(cases, decoded, hand["v2"]["all"]["right"])]
    lines += _missed_flags(flagged_rows, flagged, "Flagged cases without their flag")
    OUT_MD.write_text("\n".join(lines) + "\n", encoding="utf-8")
    for scores in (hand, report["heldout"], *(report[entry.stem] for entry in LATER_SETS)):
        for version in scores.values():
            for block in (version["all"], *version["categories"].values()):
                block.pop("right", None)
    for block in (
        *report["test_split"].values(),
        *(m for v in report["test_split_categories"].values() for m in v.values()),
    ):
        block.pop("right", None)
    OUT_JSON.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print("\n".join(lines))
    print(f"wrote {OUT_MD} and {OUT_JSON}")


if __name__ == "__main__":
    main()
