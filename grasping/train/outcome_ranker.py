"""Training the outcome ranker (`grasping.outcome_ranker`) on collected physics outcomes.

    python -m grasping.train.outcome_ranker data/outcomes/*.npz [--checkpoint PATH] [--out PATH]

The files come from `cell.evaluation.outcomes`, run with the same weights (`--checkpoint`,
the shipped ones by default); the ranker is saved beside them (`ranker_path`), where
`grasping.load_model` finds it, unless `--out` says otherwise. A share of the objects
(`--val`) is held out; the ranker (a PointNet over the two grippers' patches and an MLP
head over its embeddings and the pair features; `--no-patches`: the MLP on the features
alone) is trained with binary cross-entropy (Adam, weight decay) and the epoch with the
best held-out top-5 success is kept (`--select loss`: the lowest held-out loss). Printed
per epoch: the held-out loss, and what matters to the cell, the held-out rankings' top-5
success among the pairs collected for them (each row's best 64), ordered by the network
and by the ranker, per condition. With `--val 0`
every object trains and the epoch count is `--epochs` (choose it from a run with
held-out objects).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from grasping.errors import DatasetError, GraspingError
from grasping.outcome_ranker import (
    PAIR_FEATURES,
    OutcomeRanker,
    pair_features,
    pair_patches,
    ranker_path,
    weights_fingerprint,
)
from grasping.predictor import default_checkpoint_path

TOP = 5  # the ranks the benchmark's top-1 % of 512 holds
CONDITIONS = ("normal", "disturbance")  # the trial simulator's (`sim_cell.grasp_trial.CONDITIONS`)
# The disturbance outcome's share of a pair's target where both were simulated. Measured
# on 144 held-out objects (top 5 of 64, normal / disturbance): normal outcomes alone
# 78.5 / 57.0 %, this weight 78.7 / 61.4 %, an even mean 76.6 / 62.1 %, the network's own
# order 71.2 / 51.0 %.
DISTURBANCE_WEIGHT = 0.25
# What picks the epoch kept. The held-out loss bottoms out early while the top-5 success
# still climbs (180 held-out objects, seeds 14-18: loss best at epoch 3, 76.9 / 60.6 %;
# epoch 8 79.7 / 65.9 %): the ranking is what the cell uses, not the calibration.
SELECTIONS = ("success", "loss")
POINT_WIDTHS = (64, 128, 128)  # the PointNet's per-point layers


def load_outcomes(
    paths: list[Path], disturbance_weight: float = DISTURBANCE_WEIGHT, patches: bool = True
) -> dict[str, np.ndarray]:
    """The files' pairs with their `pair_features` (and, with `patches`, their `pair_patches`
    as `patch_local` and `patch_valid`), one row per pair: files of the same
    objects' pairs under other conditions (`cell.evaluation.outcomes --condition`) are
    joined on (object, row, rank). `success`, the training target, is a pair's outcomes
    weighted `1 - disturbance_weight` (normal) and `disturbance_weight` (disturbance) where
    it was tried in both, its one outcome otherwise; `normal` and `disturbance` each (NaN
    where not tried); `group` numbers each (object, row) ranking."""
    if not 0.0 <= disturbance_weight <= 1.0:
        raise DatasetError(f"the disturbance weight must be in [0, 1], got {disturbance_weight!r}")
    index: dict[tuple[str, int, int], int] = {}
    groups: dict[tuple[str, int], int] = {}
    objects: dict[str, int] = {}
    columns: dict[str, list] = {"features": [], "rank": [], "group": [], "object": [], "local": [], "valid": []}
    outcomes: dict[str, dict[int, float]] = {condition: {} for condition in CONDITIONS}
    for path in paths:
        if not Path(path).is_file():
            raise DatasetError(f"outcome file {str(path)!r} does not exist")
        with np.load(path, allow_pickle=False) as data:
            condition = str(data["condition"]) if "condition" in data.files else "normal"
            if condition not in outcomes:
                raise DatasetError(f"{path}: unknown condition {condition!r}. Available: {list(CONDITIONS)}")
            labels = [str(label) for label in data["labels"]]
            if "viewpoints" not in data.files:
                raise DatasetError(f"{path} has no camera positions (`viewpoints`): collect it again")
            viewpoints = data["viewpoints"].astype(np.float64)
            for obj, row in sorted(set(zip(data["object"].tolist(), data["row"].tolist()))):
                rows = np.flatnonzero((data["object"] == obj) & (data["row"] == row))
                label = labels[obj]
                if (label, row) not in groups:
                    groups[(label, row)] = len(groups)
                    objects.setdefault(label, len(objects))
                    cloud = data["points"][obj].astype(np.float64)
                    features = pair_features(
                        cloud, data["poses"][rows], data["widths"][rows], data["ranking"][rows], viewpoints[obj]
                    )
                    if patches:
                        local, valid = pair_patches(cloud, data["poses"][rows])
                        columns["local"].extend(local)
                        columns["valid"].extend(valid)
                    for k, r in enumerate(rows):
                        index[(label, row, int(data["rank"][r]))] = len(columns["rank"])
                        columns["features"].append(features[k])
                        columns["rank"].append(int(data["rank"][r]))
                        columns["group"].append(groups[(label, row)])
                        columns["object"].append(objects[label])
                for r in rows:
                    at = index.get((label, row, int(data["rank"][r])))
                    if at is not None:
                        outcomes[condition][at] = float(data["success"][r])
    n = len(columns["rank"])
    patch_local, patch_valid = columns.pop("local"), columns.pop("valid")
    out = {k: np.asarray(v) for k, v in columns.items()}
    if patches:
        out["patch_local"], out["patch_valid"] = np.asarray(patch_local, np.float32), np.asarray(patch_valid, bool)
    out["features"] = np.asarray(columns["features"], np.float32).reshape(n, len(PAIR_FEATURES))
    for condition, found in outcomes.items():
        out[condition] = np.full(n, np.nan, np.float32)
        out[condition][list(found)] = list(found.values())
    normal, disturbance = out["normal"], out["disturbance"]
    both = (1 - disturbance_weight) * normal + disturbance_weight * disturbance
    out["success"] = np.where(np.isnan(disturbance), normal, np.where(np.isnan(normal), disturbance, both))
    return out


def top_success(score: np.ndarray, success: np.ndarray, group: np.ndarray) -> float:
    """Mean over groups of the success of their `TOP` highest-scored trials [%]."""
    rates = []
    for g in np.unique(group):
        rows = np.flatnonzero(group == g)
        best = rows[np.argsort(-score[rows], kind="stable")[:TOP]]
        rates.append(success[best].sum() / TOP)
    return 100.0 * float(np.mean(rates))


def held_out_rates(data: dict[str, np.ndarray], val: np.ndarray, score: np.ndarray) -> dict[str, float]:
    """The held-out rankings' top-`TOP` success [%] by `score`, per condition tried."""
    rates = {}
    for condition in CONDITIONS:
        rows = val & np.isfinite(data[condition])
        if rows.any():
            rates[condition] = top_success(score[rows], data[condition][rows], data["group"][rows])
    return rates


def held_out_success(data: dict[str, np.ndarray], val: np.ndarray, score: np.ndarray) -> str:
    """`held_out_rates` as text."""
    return ", ".join(f"{condition} {rate:.1f} %" for condition, rate in held_out_rates(data, val, score).items())


def selection_score(rates: dict[str, float], disturbance_weight: float) -> float:
    """One figure to pick an epoch by: the conditions' top-`TOP` success weighted as the target is."""
    weights = {"normal": 1.0 - disturbance_weight, "disturbance": disturbance_weight}
    total = sum(weights[c] for c in rates)
    return sum(weights[c] * rate for c, rate in rates.items()) / total if total > 0 else 0.0


def mlp(widths: list[int]) -> torch.nn.Sequential:
    """Linear layers of these widths, ReLU between them."""
    layers: list[torch.nn.Module] = []
    for k in range(len(widths) - 1):
        layers += [torch.nn.Linear(widths[k], widths[k + 1]), torch.nn.ReLU()]
    return torch.nn.Sequential(*layers[:-1])


class RankerNet(torch.nn.Module):
    """`OutcomeRanker`'s network in torch: a PointNet over the two patches (none without
    `point_widths`) and the head over [e_1 + e_2, |e_1 - e_2|, features]."""

    def __init__(self, n_features: int, hidden: int, point_widths: tuple[int, ...] = ()) -> None:
        super().__init__()
        self.point = mlp([3, *point_widths]) if point_widths else None
        width = n_features + (2 * point_widths[-1] if point_widths else 0)
        self.head = mlp([width, 2 * hidden, hidden, 1] if point_widths else [width, hidden, hidden, 1])

    def forward(self, features: torch.Tensor, local: torch.Tensor | None, valid: torch.Tensor | None) -> torch.Tensor:
        h = features
        if self.point is not None and local is not None and valid is not None:
            e = self.point(local).masked_fill(~valid[..., None], -1e9).amax(dim=-2)  # (B, 2, E)
            e = torch.where(valid.any(dim=-1, keepdim=True), e, torch.zeros_like(e))
            h = torch.cat([e[:, 0] + e[:, 1], (e[:, 0] - e[:, 1]).abs(), features], dim=1)
        return self.head(h)[:, 0]

    def export(self, mean: np.ndarray, std: np.ndarray) -> OutcomeRanker:
        def layers(seq: torch.nn.Sequential | None, dtype: type) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
            linear = [m for m in (seq or []) if isinstance(m, torch.nn.Linear)]
            return tuple(
                (m.weight.detach().numpy().T.astype(dtype), m.bias.detach().numpy().astype(dtype)) for m in linear
            )

        return OutcomeRanker(layers(self.head, np.float64), mean, std, point_layers=layers(self.point, np.float32))


def train(
    data: dict[str, np.ndarray], val_share: float, epochs: int, hidden: int, seed: int,
    select: str = "success", disturbance_weight: float = DISTURBANCE_WEIGHT,
) -> tuple[OutcomeRanker, int]:  # fmt: skip
    """(the ranker of the best held-out epoch, or of the last without held-out objects; that
    epoch). Best: the highest held-out top-`TOP` success (`selection_score`), or with
    `select="loss"` the lowest held-out loss. It reads the patches where `data` has them
    (`load_outcomes(patches=True)`)."""
    if select not in SELECTIONS:
        raise DatasetError(f"select {select!r}: choose one of {list(SELECTIONS)}")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    objects = np.unique(data["object"])
    held = rng.choice(objects, size=int(round(val_share * len(objects))), replace=False)
    val = np.isin(data["object"], held)
    X, y = data["features"].astype(np.float64), data["success"]
    mean, std = X[~val].mean(axis=0), X[~val].std(axis=0) + 1e-6
    Xt = torch.as_tensor((X - mean) / std, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    with_patches = "patch_local" in data
    local = torch.as_tensor(data["patch_local"]) if with_patches else None
    valid = torch.as_tensor(data["patch_valid"]) if with_patches else None
    net = RankerNet(X.shape[1], hidden, POINT_WIDTHS if with_patches else ())

    def logits_of(rows: np.ndarray) -> torch.Tensor:
        return net(Xt[rows], None if local is None else local[rows], None if valid is None else valid[rows])

    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    train_rows = np.flatnonzero(~val)
    if val.any():
        base = held_out_success(data, val, -data["rank"].astype(np.float64))
        print(f"held-out: {len(held)} objects, top-{TOP} success by the network's ranking {base}")
    best: tuple[float, int, OutcomeRanker | None] = (np.inf, 0, None)
    for epoch in range(1, epochs + 1):
        net.train()
        for batch in np.array_split(rng.permutation(train_rows), max(1, len(train_rows) // 256)):
            optimiser.zero_grad()
            loss = loss_fn(logits_of(batch), yt[batch])
            loss.backward()
            optimiser.step()
        net.eval()
        if not val.any():
            best = (0.0, epoch, net.export(mean, std))
            continue
        with torch.no_grad():
            logits = torch.cat([logits_of(rows) for rows in np.array_split(np.arange(len(y)), max(1, len(y) // 2048))])
        val_loss = float(loss_fn(logits[val], yt[val]))
        rates = held_out_rates(data, val, logits.numpy().astype(np.float64))
        ranked = ", ".join(f"{condition} {rate:.1f} %" for condition, rate in rates.items())
        print(f"epoch {epoch:3d}  held-out loss {val_loss:.4f}  top-{TOP} by the ranker {ranked}", flush=True)
        worse = val_loss if select == "loss" else -selection_score(rates, disturbance_weight)
        if worse < best[0]:
            best = (worse, epoch, net.export(mean, std))
    assert best[2] is not None  # epochs >= 1
    return best[2], best[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--checkpoint", type=Path, default=None, help="the weights the outcomes came from")
    parser.add_argument("--out", type=Path, default=None, help="default: beside the checkpoint")
    parser.add_argument("--val", type=float, default=0.2, help="share of the objects held out (0: none)")
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--hidden", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--disturbance-weight", type=float, default=DISTURBANCE_WEIGHT)
    parser.add_argument("--no-patches", action="store_true", help="the MLP on the pair features alone")
    parser.add_argument("--select", default="success", choices=SELECTIONS,
                        help="keep the epoch of the best held-out top-5 success (default) or loss")  # fmt: skip
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 leaves the other core free)")
    args = parser.parse_args(argv)
    if args.epochs < 1 or args.threads < 1:
        print("error: --epochs and --threads must be positive numbers", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    try:
        data = load_outcomes(args.files, args.disturbance_weight, patches=not args.no_patches)
    except GraspingError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{len(data['success'])} pairs, {100 * data['success'].mean():.1f} % lifted (their targets' mean)")
    ranker, epoch = train(data, args.val, args.epochs, args.hidden, args.seed, args.select, args.disturbance_weight)
    checkpoint = default_checkpoint_path() if args.checkpoint is None else args.checkpoint
    out = ranker_path(checkpoint) if args.out is None else args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    replace(ranker, checkpoint_sha=weights_fingerprint(checkpoint)).save(out)
    print(f"saved epoch {epoch} to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
