"""``dmloco collect``: the Minari datasets (clean, DART, DAgger, the test sample)."""

from __future__ import annotations

import argparse

from dmloco_algos.data.collection import SAMPLE_DATASET as SAMPLE_ID
from dmloco_gym.gaits import GAITS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``collect``."""
    collect = subparsers.add_parser("collect", help="build the Minari expert datasets under datasets/")
    collect.add_argument("--gait", action="append", choices=GAITS, help="gaits to collect (default all four)")
    collect.add_argument("--episodes-per-gait", type=int, default=75, help="kept episodes per gait (75 x 4 = 300)")
    collect.add_argument("--policy", default="expert", help="'expert' (expert-<gait> for each gait) or a policy name")
    collect.add_argument("--seed", type=int, default=0)
    collect.add_argument(
        "--sample", action="store_true", help=f"the small committed test dataset {SAMPLE_ID}: 1 episode of 2 s per gait"
    )
    collect.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="execute expert action + N(0, SIGMA^2), keep the expert's label in infos (DART); writes only "
        "dmloco/aliengo-multigait-dart-v0",
    )
    collect.add_argument(
        "--driver",
        metavar="POLICY",
        help="a policy (name or .pt path) that acts while the experts label (DAgger); writes only "
        "dmloco/aliengo-multigait-dagger-v0",
    )
    collect.add_argument(
        "--no-align-phase",
        action="store_true",
        help="with --driver: label on the env's gait clock instead of the driver's phase (the labels then "
        "disagree with the driver; see the README's DAgger section)",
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


def run_collect(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dmloco_algos.data.collection import DAGGER_DATASET, DART_DATASET, collect
    from dmloco_algos.registry import load_policy

    gaits = args.gait or list(GAITS)
    policies = {gait: load_policy(f"expert-{gait}" if args.policy == "expert" else args.policy) for gait in gaits}
    algorithm = (
        "DMLoco-Gym gait experts (PPO residual on the reference controller)" if args.policy == "expert" else args.policy
    )
    kwargs = {}
    if args.action_noise:
        kwargs = dict(names={"multigait": DART_DATASET}, per_gait=False, action_noise=args.action_noise)
    if args.driver:
        kwargs.update(
            names={"multigait": DAGGER_DATASET},
            per_gait=False,
            driver=load_policy(args.driver),
            driver_name=args.driver,
            align_phase=not args.no_align_phase,
        )
        if not args.no_align_phase:
            algorithm += ", re-phased to the driver's gait phase"
    if args.sample:  # short episodes, no quality filter: a fixture for tests, not training data
        kwargs = dict(names={"multigait": SAMPLE_ID}, steps=100, keep_gait_accuracy=0.0, per_gait=False)
    if args.dataset_id:
        from minari.dataset.minari_dataset import parse_dataset_id

        parse_dataset_id(args.dataset_id)  # a malformed id fails now, not after the collection
        kwargs.update(names={"multigait": args.dataset_id}, per_gait=False)
    if args.random_initial_phase:
        kwargs["env_options"] = {"initial_phase": None}
    episodes = 1 if args.sample else args.episodes_per_gait
    with tqdm(desc="collect", unit="episode") as bar:
        datasets = collect(policies, episodes, args.seed, algorithm, progress=bar.update, **kwargs)
    for name, dataset in datasets.items():
        print(f"{name}: {dataset.total_episodes} episodes, {dataset.total_steps} steps")
    return 0
