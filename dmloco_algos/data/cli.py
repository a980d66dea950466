"""``dmloco collect``: the Minari datasets (clean, DART, DAgger, the test sample).

Flags map onto one :class:`~dmloco_algos.data.spec.CollectionSpec` (:func:`spec_from_args`); a
combination the collection cannot honour is refused before anything runs (:func:`refusals`).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from dmloco_algos.common.config_cli import add_config_arguments
from dmloco_algos.data.minari_io import DAGGER_DATASET, DART_DATASET, SAMPLE_DATASET
from dmloco_algos.data.spec import MULTIGAIT, CollectionSpec, dataset_id_error
from dmloco_gym.gaits import GAITS

DEFAULT_EPISODES_PER_GAIT: int = 75
"""Kept episodes per gait without ``--episodes-per-gait`` (75 x 4 = 300)."""
SAMPLE_SPEC: dict[str, Any] = dict(
    episodes_per_gait=1, steps=100, keep_gait_accuracy=0.0, per_gait=False, names={MULTIGAIT: SAMPLE_DATASET}
)
"""``--sample``: short episodes, no quality filter: a fixture for tests, not training data."""
EXPERT_ALGORITHM: str = "DMLoco-Gym gait experts (PPO residual on the reference controller)"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``collect``."""
    collect = subparsers.add_parser(
        "collect",
        help="build the Minari expert datasets (under MINARI_DATASETS_PATH; in a checkout, its datasets/)",
    )
    collect.add_argument("--gait", action="append", choices=GAITS, help="gaits to collect (default all four)")
    collect.add_argument("--policy", default="expert", help="'expert' (expert-<gait> for each gait) or a policy name")
    add_config_arguments(
        collect,
        CollectionSpec,
        only=("episodes_per_gait", "seed", "action_noise", "align_phase"),
        help={
            "episodes_per_gait": f"kept episodes per gait (default {DEFAULT_EPISODES_PER_GAIT}: "
            f"{DEFAULT_EPISODES_PER_GAIT} x 4 = {4 * DEFAULT_EPISODES_PER_GAIT}; not with --sample)",
            "action_noise": "execute expert action + N(0, SIGMA^2), keep the expert's label in infos (DART); "
            f"writes only {DART_DATASET}; not with --driver",
            "align_phase": "with --driver: --no-align-phase labels on the env's gait clock instead of the driver's "
            "phase (the labels then disagree with the driver; see the README's DAgger section)",
        },
        metavar={"action_noise": "SIGMA", "episodes_per_gait": "N"},
    )
    collect.add_argument(
        "--sample",
        action="store_true",
        help=f"the small committed test dataset {SAMPLE_DATASET}: 1 episode of 2 s per gait",
    )
    collect.add_argument(
        "--driver",
        metavar="POLICY",
        help=f"a policy (name or .pt path) that acts while the experts label (DAgger); writes only {DAGGER_DATASET}",
    )
    collect.add_argument(
        "--random-initial-phase",
        action="store_true",
        help="start each episode's gait clock at a random phase (initial_phase=None), as before phase 0 was the default",
    )
    collect.add_argument(
        "--dataset-id",
        metavar="ID",
        help="write the combined dataset under this id instead (e.g. a second DART set at another noise level)",
    )
    collect.set_defaults(run=run_collect)


def refusals(args: argparse.Namespace) -> list[str]:
    """What in ``args`` ``dmloco collect`` cannot honour, one sentence per conflict (empty: none)."""
    out = []
    if not np.isfinite(args.action_noise) or args.action_noise < 0:
        out.append(f"--action-noise {args.action_noise} must be a finite number >= 0")
    if args.episodes_per_gait is not None and args.episodes_per_gait < 1:
        out.append(f"--episodes-per-gait {args.episodes_per_gait} must be at least 1 (an empty dataset is no dataset)")
    if args.seed < 0:
        out.append(f"--seed {args.seed} must be an integer >= 0")
    id_error = dataset_id_error(args.dataset_id) if args.dataset_id is not None else ""
    if id_error:
        out.append(f"--dataset-id {args.dataset_id!r}: {id_error}")
    if args.sample:
        ignored = [
            flag
            for flag, given in (
                ("--action-noise", args.action_noise != 0),
                ("--driver", args.driver is not None),
                ("--no-align-phase", not args.align_phase),
                ("--episodes-per-gait", args.episodes_per_gait is not None),
            )
            if given
        ]
        if ignored:
            out.append(
                f"--sample collects the fixed test fixture (1 clean episode of 2 s per gait); it cannot honour "
                f"{', '.join(ignored)}"
            )
        return out
    if args.driver is not None and args.action_noise:
        out.append("--action-noise with --driver: DART noise on a driver's actions is not supported")
    if args.driver is None and not args.align_phase:
        out.append("--no-align-phase needs --driver (the experts act on their own clock without one)")
    return out


def spec_from_args(args: argparse.Namespace, driver: Any = None) -> CollectionSpec:
    """The collection ``args`` ask for (``driver``: the loaded ``--driver`` policy)."""
    if args.sample:
        fields: dict[str, Any] = dict(SAMPLE_SPEC)
    elif driver is not None:
        fields = dict(
            names={MULTIGAIT: DAGGER_DATASET},
            per_gait=False,
            driver=driver,
            driver_name=args.driver,
            align_phase=args.align_phase,
        )
    elif args.action_noise:
        fields = dict(names={MULTIGAIT: DART_DATASET}, per_gait=False, action_noise=args.action_noise)
    else:
        fields = {}
    if "episodes_per_gait" not in fields:  # 0 is refused, not taken for the default
        given = args.episodes_per_gait
        fields["episodes_per_gait"] = DEFAULT_EPISODES_PER_GAIT if given is None else given
    if args.dataset_id:
        fields.update(names={MULTIGAIT: args.dataset_id}, per_gait=False)
    if args.random_initial_phase:
        fields["env_options"] = {"initial_phase": None}
    return CollectionSpec(seed=args.seed, **fields)


def run_collect(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dmloco_algos.data.collection import collect
    from dmloco_algos.data.minari_io import datasets_root
    from dmloco_algos.registry import load_policy

    refused = refusals(args)
    if refused:
        raise ValueError("; ".join(refused))
    spec = spec_from_args(args, load_policy(args.driver) if args.driver and not args.sample else None)
    gaits = args.gait or list(GAITS)
    policies = {gait: load_policy(f"expert-{gait}" if args.policy == "expert" else args.policy) for gait in gaits}
    algorithm = EXPERT_ALGORITHM if args.policy == "expert" else args.policy
    if spec.driven and spec.align_phase:
        algorithm += ", re-phased to the driver's gait phase"
    with tqdm(desc="collect", unit="episode") as bar:
        datasets = collect(policies, spec, algorithm, progress=bar.update)
    for name, dataset in datasets.items():
        print(f"{name}: {dataset.total_episodes} episodes, {dataset.total_steps} steps, under {datasets_root()}")
    return 0
