"""`cell train`: train BiGraspFormer on a dataset made by `cell dataset`."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cell import arguments
from grasping.errors import DatasetError

HELP = "Train BiGraspFormer on `cell dataset` folders (anchored heads: dense targets; paper heads: Hungarian matching)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        required=True,
        nargs="+",
        type=arguments.existing_dir,
        metavar="DIR",
        help="dataset folder(s) written by `cell dataset`",
    )
    parser.add_argument(
        "--preset", default="small", help="model preset: small, large, paper or small_detr (default: small)"
    )
    parser.add_argument(
        "--minutes", type=arguments.positive_float, default=30.0, help="training time budget [min] (default: 30)"
    )
    parser.add_argument(
        "--max-steps", type=arguments.positive_int, default=None, help="stop after this many steps (default: no limit)"
    )
    parser.add_argument(
        "--out",
        required=True,
        type=arguments.output_file(),
        metavar="CKPT",
        help="checkpoint to write (rewritten at every validation)",
    )
    parser.add_argument(
        "--resume", default=None, type=arguments.existing_file, metavar="CKPT", help="continue from this checkpoint"
    )
    parser.add_argument(
        "--init",
        default=None,
        type=arguments.existing_file,
        metavar="CKPT",
        help="start a new run from this checkpoint's weights where they fit",
    )
    parser.add_argument(
        "--ranking",
        default=None,
        choices=("quality", "lift"),
        help="anchored heads: rank pairs by predicted DA2 quality or by predicted simulated lift (default: the preset's)",
    )
    parser.add_argument(
        "--log-file",
        default=None,
        type=arguments.output_file(),
        metavar="PATH",
        help="text log to append to (default: <out>.log)",
    )
    parser.add_argument(
        "--batch-size", type=arguments.positive_int, default=8, help="objects per step (per process under torchrun)"
    )
    parser.add_argument(
        "--lr", type=arguments.positive_float, default=5e-4, help="AdamW learning rate (default: 5e-4, the paper's)"
    )
    parser.add_argument(
        "--val-every", type=arguments.positive_int, default=100, help="validate and checkpoint every N steps"
    )
    parser.add_argument(
        "--warmup",
        type=arguments.non_negative_int,
        default=0,
        metavar="STEPS",
        help="linear learning-rate warm-up (default: none)",
    )
    parser.add_argument(
        "--lr-patience",
        type=arguments.positive_int,
        default=None,
        metavar="N",
        help="halve the learning rate after N validations without improvement (default: never)",
    )
    parser.add_argument(
        "--min-lr",
        type=arguments.positive_float,
        default=1e-5,
        help="with --lr-patience: the lowest learning rate (default: 1e-5)",
    )
    parser.add_argument(
        "--until-plateau",
        action="store_true",
        help="with --lr-patience: stop when the learning rate would fall below --min-lr",
    )
    parser.add_argument(
        "--log-every", type=arguments.positive_int, default=10, help="log training losses every N steps"
    )
    parser.add_argument(
        "--bpm-warmup",
        type=arguments.non_negative_int,
        default=300,
        help="steps on annotated pairs before the Bimanual Pair Matcher",
    )
    parser.add_argument(
        "--target-singles",
        type=arguments.positive_int,
        default=128,
        help="target single grasps per sample (paper: 128)",
    )
    parser.add_argument("--no-bpm", action="store_true", help="train the generator on annotated pairs only")
    parser.add_argument(
        "--train-only",
        nargs="+",
        default=(),
        metavar="MODULE",
        help="train only these modules of the network (anchored: encoder, proposer, generator); "
        "the rest stay frozen, in eval mode (default: train everything)",
    )
    parser.add_argument("--seed", type=arguments.seed, default=0)
    parser.add_argument(
        "--threads", type=arguments.positive_int, default=None, help="torch CPU threads (default: torch's choice)"
    )
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when available)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `cell --help` imports every command module, and these load torch.
    import torch

    from grasping.dataset import DatasetIndex
    from grasping.model import build_model, get_preset
    from grasping.train import TrainConfig, train
    from grasping.train.dataset_objects import load_training_objects
    from grasping.train.trainer import frozen_modules

    get_preset(args.preset)  # fail early on an unknown preset, or module to train
    if args.train_only:
        frozen_modules(build_model(get_preset(args.preset)), tuple(args.train_only))
    n_listed = sum(
        len(DatasetIndex(d).require("train")) for d in args.data
    )  # an empty folder fails here, before any work
    if args.threads:
        torch.set_num_threads(args.threads)
    config = TrainConfig(
        preset=args.preset,
        batch_size=args.batch_size,
        lr=args.lr,
        minutes=args.minutes,
        max_steps=args.max_steps,
        val_every=args.val_every,
        log_every=args.log_every,
        bpm=not args.no_bpm,
        bpm_warmup_steps=args.bpm_warmup,
        n_target_singles=args.target_singles,
        seed=args.seed,
        warmup_steps=args.warmup,
        lr_patience=args.lr_patience,
        min_lr=args.min_lr,
        stop_on_plateau=args.until_plateau,
        train_only=tuple(args.train_only),
    )
    dense = get_preset(args.preset).head == "anchored"
    train_objects = load_training_objects(args.data, "train", progress=not args.json, dense=dense)
    val_objects = load_training_objects(args.data, "val", progress=not args.json, dense=dense)
    if not train_objects:
        raise DatasetError(f"none of the {n_listed} train objects in {args.data!r} has grasp labels and a cloud")
    out = Path(args.out)
    log_path = Path(args.log_file) if args.log_file else out.with_suffix(".log")
    result = train(
        train_objects,
        val_objects,
        config,
        out,
        resume=args.resume,
        log_path=log_path,
        progress=True,
        device=args.device,
        model_config=get_preset(args.preset).with_changes(ranking=args.ranking) if args.ranking else None,
        init=args.init,
    )
    summary = {
        "checkpoint": result.checkpoint,
        "log": str(log_path),
        "steps": result.steps,
        "seconds": round(result.seconds, 1),
        "train": result.train,
        "val": result.val,
        "n_train": len(train_objects),
        "n_val": len(val_objects),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"trained {result.steps} steps in {result.seconds / 60:.1f} min -> {result.checkpoint}")
        print("val: " + " ".join(f"{k}={v:.4f}" for k, v in sorted(result.val.items())), file=sys.stdout)
    return 0
