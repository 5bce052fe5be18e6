"""Re-select a finished run's network on more validation episodes (``mrpp-bench select``).

Training keeps the online network of every evaluation (``snapshots/``) and chooses ``best.pt``
on the config's ``eval_episodes`` validation episodes (100 for the shipped static run). A choice
on 100 episodes is noisy to a point or two; ``reselect`` scores, at every evaluation point (or
the last few), the mean of the last ``average`` snapshots on as many episodes as asked, exactly
as training's ``evaluate`` does, and writes the best one as a checkpoint that ``dqn:PATH`` loads.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mrpp_bench.agents.checkpoint import (
    Checkpoint,
    CheckpointError,
    SeedSplit,
    load_checkpoint,
    save_checkpoint,
)
from mrpp_bench.agents.dqn import (
    SNAPSHOT_DIR,
    _network_with,
    _write_csv,
    average_weights,
    evaluate,
    resumable_part,
    selection_score,
)

_SNAPSHOT_NAME = re.compile(r"frames_(\d+)\.pt")


@dataclass(frozen=True)
class Selection:
    """What ``reselect`` scored and chose.

    ``rows`` hold, per evaluation point scored: ``frame``, ``averaged`` (snapshots in the mean),
    ``reached``, ``success``, ``path_ratio_arrived`` and ``score`` (``selection_score``).
    ``best`` is the row with the highest score (the earliest on a tie).
    """

    rows: list[dict[str, Any]]
    best: dict[str, Any]
    out: Path


def load_snapshots(run_dir: str | Path) -> list[tuple[int, Checkpoint]]:
    """A run's snapshots as ``(frames, checkpoint)``, oldest first.

    Raises:
        CheckpointError: If the folder has no snapshots or they come from different runs.
    """
    folder = Path(run_dir) / SNAPSHOT_DIR
    if Path(run_dir).name == SNAPSHOT_DIR and not folder.is_dir():
        raise CheckpointError(f"{run_dir} is a run's snapshot folder: give the run folder above it")
    matches = ((_SNAPSHOT_NAME.fullmatch(p.name), p) for p in folder.glob("frames_*.pt"))
    # By frame count, not by name (names sort wrongly past 8 digits).
    numbered = sorted((int(m.group(1)), p) for m, p in matches if m)
    paths = [p for _, p in numbered]
    if not paths:
        raise CheckpointError(
            f"{folder} holds no frames_NNNNNNNN.pt snapshots: give the folder of a run made by "
            "mrpp-bench train 0.3 or later (it keeps one snapshot per evaluation)"
        )
    snapshots = [(frames, load_checkpoint(p)) for frames, p in numbered]
    first = snapshots[0][1]
    # A resumed run may have changed how long it runs (total_frames, max_minutes): no more.
    same_run = resumable_part(first.config.to_json())
    for frames, snapshot in snapshots[1:]:
        if (
            resumable_part(snapshot.config.to_json()) != same_run
            or snapshot.signature != first.signature
        ):
            raise CheckpointError(
                f"{folder}: the snapshot at {frames} frames comes from another config than "
                f"{paths[0].name}; keep one run's snapshots in a folder"
            )
    return snapshots


def selection_target(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Where ``reselect`` writes the chosen checkpoint: ``out``, or ``run_dir/selected.pt``.

    Raises:
        ValueError: If ``out`` is not a ``.pt`` file path (a folder, or the ``.csv`` the
            scores go to).
    """
    target = Path(out) if out is not None else Path(run_dir) / "selected.pt"
    if target.suffix != ".pt" or target.is_dir():
        raise ValueError(
            f"out {target} must be a .pt file path (the chosen checkpoint; the scores go beside "
            f"it as {target.stem}.csv), e.g. {Path(run_dir) / 'selected.pt'}"
        )
    return target


def reselect(
    run_dir: str | Path,
    *,
    average: int | None = None,
    episodes: int = 500,
    seed: int | None = None,
    last: int | None = None,
    epsilon: float | None = None,
    out: str | Path | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> Selection:
    """Score the mean of the last ``average`` snapshots at each evaluation point; keep the best.

    Args:
        run_dir: A training run's folder (``mrpp-bench train --out``).
        average: Snapshots in each mean (default: the run's ``average_last``); fewer at the
            first points, as in training.
        episodes: Validation episodes per point.
        seed: First episode seed (default: the run's ``eval_seed``, the validation seeds).
            Seeds below ``eval_seed`` are refused: training drew its worlds from them.
        last: Score only the last ``last`` evaluation points (default: all).
        epsilon: Exploration while playing (default: the run's ``eval_epsilon``).
        out: Where to write the best network, a ``.pt`` file (default
            ``run_dir/selected.pt``); the scores of every point go beside it, with ``.csv``.
        on_row: Called with each row as soon as it is scored (500 episodes take about a
            minute on one core here).

    Raises:
        CheckpointError: For a folder without snapshots.
        ValueError: For a bad ``average``, ``episodes``, ``last``, ``seed``, ``epsilon`` or
            ``out``.
    """
    target = selection_target(run_dir, out)
    snapshots = load_snapshots(run_dir)
    config, signature = snapshots[0][1].config, snapshots[0][1].signature
    train = config.train
    average = train.average_last if average is None else average
    seed = train.eval_seed if seed is None else seed
    for name, value in (("average", average), ("episodes", episodes), ("last", last)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    if epsilon is not None and not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be within [0, 1], got {epsilon}")
    if seed < train.eval_seed:
        raise ValueError(
            f"seed {seed} is below the run's eval_seed {train.eval_seed}: training drew its "
            f"worlds from seeds below it; use {train.eval_seed} or higher"
        )
    held_out = SeedSplit.of(config).held_out
    if seed + episodes > held_out:
        raise ValueError(
            f"seeds {seed}..{seed + episodes - 1} reach the held-out seeds {held_out}.. (kept "
            f"for final evaluation, never for selection): select on seeds below {held_out}"
        )
    scoring = config.replace_train(
        eval_episodes=episodes,
        eval_seed=seed,
        eval_epsilon=train.eval_epsilon if epsilon is None else epsilon,
    )
    start = 0 if last is None else max(len(snapshots) - last, 0)
    rows: list[dict[str, Any]] = []
    best, best_state = None, None
    for index in range(start, len(snapshots)):
        parts = [
            snapshot.state_dict
            for _, snapshot in snapshots[max(index - average + 1, 0) : index + 1]
        ]
        state = average_weights(parts)
        scores = evaluate(scoring, _network_with(config, signature, state), signature)
        row = {
            "frame": snapshots[index][0],
            "averaged": len(parts),
            **scores,
            "score": selection_score(scores),
        }
        rows.append(row)
        if on_row is not None:
            on_row(row)
        if best is None or row["score"] > best["score"]:  # the earliest of equal scores
            best, best_state = row, state
    meta = {
        "frames": best["frame"],
        "eval": {k: best[k] for k in ("reached", "success", "path_ratio_arrived")},
        "averaged_evaluations": best["averaged"],
        "selected_on": {
            "episodes": episodes,
            "seed": seed,
            "epsilon": scoring.train.eval_epsilon,
            "points": len(rows),
        },
    }
    save_checkpoint(target, config, signature, best_state, meta)
    _write_csv(target.with_suffix(".csv"), rows)
    return Selection(rows, best, target)
