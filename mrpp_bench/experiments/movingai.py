"""The MovingAI benchmark as the field runs it: success against agents, per map and solver.

A folder of MovingAI ``.map`` and ``.scen`` files (the user's copy of the benchmark, or files
written in the format) is played the way MAPF papers report it: for each scenario file and
solver, the first ``N`` entries of the scenario for ``N = step, 2 step, ...``, each a classical
MAPF instance (``on_goal="nothing"``) with a time limit, until the solver first fails on that
scenario (larger ``N`` then count as failures, as in the LaCAM and lacam3 papers). Every plan a
solver returns is checked (``mrpp_bench.baselines.plans.plan_error``: vertex, swap, walls,
moves, goals) before it counts as solved, and its sum of costs is counted from the plan (each
robot's last arrival), beside the lower bound (the sum of 4-connected BFS distances).

The work is split into tasks (one scenario file and one solver: its whole ramp), played by a
local process pool or Ray tasks (``mrpp_bench.experiments.sweep``'s workers); each task's rows
are written to their own file (atomically) as it finishes and the manifest records it, so
``resume`` plays only the tasks without a file. ``write_outputs`` then writes ``results.csv``,
``summary.md`` (success per agent count, the largest count solved, SoC over the lower bound,
runtimes), ``figures/success.png`` and a ``README.md`` with the command, commit and wall time.

Solvers: ``lacam`` (compiled LaCAM, classical), ``pibt`` (compiled one-shot PIBT),
``lacam_star`` (LaCAM* for the exact sum of costs: small instances), and pymapf's ``lacam``,
``pibt``, ``cbs`` and ``lns`` as ``pymapf_lacam``, ``pymapf_pibt``, ``cbs``, ``lns``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

import mrpp_bench
from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.maps import MapFormatError, load_movingai_map, load_movingai_scen

#: The solvers the runner knows, and what each one is.
SOLVERS: dict[str, str] = {
    "lacam": "mrpp-bench's compiled LaCAM (classical, LaCAM3's swap)",
    "pibt": "mrpp-bench's compiled one-shot PIBT (with swap)",
    "lacam_star": "mrpp-bench's LaCAM* (exact sum of costs; small instances)",
    "pymapf_lacam": "pymapf's LaCAM (pure Python)",
    "pymapf_pibt": "pymapf's PIBT (pure Python)",
    "cbs": "pymapf's CBS (optimal)",
    "lns": "pymapf's MAPF-LNS",
}
MANIFEST = "manifest.json"
TASK_DIR = "tasks"


class BenchmarkError(ValueError):
    """A bad benchmark folder, solver list or results folder (the message says the fix)."""


@dataclass(frozen=True)
class Task:
    """One scenario file and one solver: the instances of its ramp of agent counts."""

    map_path: str
    scen_path: str
    solver: str
    counts: tuple[int, ...]
    time_limit: float
    seed: int = 0

    @property
    def key(self) -> str:
        return f"{Path(self.scen_path).stem}__{self.solver}"


def find_instances(folder: str | Path) -> list[tuple[Path, Path]]:
    """The ``(map, scen)`` pairs of a folder (searched recursively): each ``.scen`` with the
    ``.map`` its entries name (in the same folder tree).

    Raises:
        BenchmarkError: for a folder without ``.scen`` files, or a scenario whose map is
            missing or whose file is malformed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise BenchmarkError(f"{folder} is not a folder: give the folder of .map and .scen files")
    maps = {path.name: path for path in folder.rglob("*.map")}
    pairs = []
    for scen in sorted(folder.rglob("*.scen")):
        try:
            entries = load_movingai_scen(scen)
        except MapFormatError as err:
            raise BenchmarkError(str(err)) from err
        if not entries:
            raise BenchmarkError(f"{scen} holds no entries")
        name = Path(entries[0].map_name).name
        if name not in maps:
            raise BenchmarkError(
                f"{scen} is for the map {name!r}, which is not in {folder}: put the .map "
                "files beside the scenarios"
            )
        pairs.append((maps[name], scen))
    if not pairs:
        raise BenchmarkError(f"{folder} holds no .scen files (MovingAI scenarios)")
    return pairs


def ramp(entries: int, step: int, max_agents: int | None) -> tuple[int, ...]:
    """The agent counts of a scenario: ``step, 2 step, ...`` up to its entries (or
    ``max_agents``)."""
    top = entries if max_agents is None else min(entries, max_agents)
    return tuple(range(step, top + 1, step))


def solve_instance(
    solver: str,
    obstacles: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    time_limit: float,
    seed: int = 0,
) -> dict[str, Any]:
    """One instance with one solver: ``solved``, ``runtime_s``, ``sum_of_costs``,
    ``makespan``, ``nodes`` and ``reason`` (why not solved). A plan that fails the check is
    a failure, named in ``reason``."""
    from mrpp_bench.baselines.classical import (
        lacam_classical,
        lacam_star_classical,
        pibt_classical,
    )
    from mrpp_bench.baselines.mapf import pymapf_plan
    from mrpp_bench.baselines.plans import plan_error, sum_of_costs

    begin = time.perf_counter()
    if solver in ("lacam", "pibt", "lacam_star"):
        run = {"lacam": lacam_classical, "pibt": pibt_classical, "lacam_star": lacam_star_classical}
        options: dict[str, Any] = {"time_limit": time_limit, "seed": seed}
        if solver == "lacam_star":
            options["max_iterations"] = 10**9  # the time limit ends it
        plan = run[solver](obstacles, starts, goals, **options)
        paths = plan.paths if plan.solved else None
        nodes, reason, runtime = plan.nodes, plan.reason, plan.runtime_s
    else:
        algorithm = {"pymapf_lacam": "lacam", "pymapf_pibt": "pibt"}.get(solver, solver)
        paths, nodes, _ = pymapf_plan(
            algorithm, obstacles, starts, goals, {"time_limit": time_limit}, seed
        )
        runtime = time.perf_counter() - begin
        reason = "" if paths is not None else "no plan within the time limit"
    row = {"solved": False, "runtime_s": runtime, "sum_of_costs": math.nan}
    row |= {"makespan": math.nan, "nodes": int(nodes), "reason": reason}
    if paths is not None:
        error = plan_error(obstacles, starts, goals, paths)
        if error is not None:
            row["reason"] = f"invalid plan: {error}"
        elif runtime > time_limit * 1.05 + 0.5:
            row["reason"] = f"over the time limit ({runtime:.1f} s)"
        else:
            at = (paths == goals[None]).all(axis=2)
            away = np.flatnonzero((~at).any(axis=1))
            row |= {"solved": True, "sum_of_costs": sum_of_costs(paths, goals)}
            row["makespan"] = int(away[-1]) + 1 if away.size else 0
    return row


def run_task(task: Task) -> list[dict[str, Any]]:
    """Play a task's ramp: one row per agent count until (and including) the first failure."""
    from mrpp_bench.baselines.classical import _distances32, _flat, warm_kernels
    from mrpp_bench.baselines.pibt import neighbour_table

    warm_kernels()  # compiling is not a solver's time
    grid = load_movingai_map(task.map_path)
    obstacles = np.ascontiguousarray(grid.obstacles)
    entries = load_movingai_scen(task.scen_path)
    starts_all = np.array([e.start for e in entries], dtype=np.int64)
    goals_all = np.array([e.goal for e in entries], dtype=np.int64)
    nbr = neighbour_table(obstacles)
    width = obstacles.shape[1]
    rows = []
    for n in task.counts:
        starts, goals = starts_all[:n], goals_all[:n]
        dist = _distances32(nbr, _flat(goals, width))
        lower = int(dist[np.arange(n), _flat(starts, width)].sum())
        row = solve_instance(task.solver, obstacles, starts, goals, task.time_limit, task.seed)
        rows.append(
            {
                "map": Path(task.map_path).stem,
                "scen": Path(task.scen_path).stem,
                "solver": task.solver,
                "agents": n,
                "lower_bound": lower,
                **row,
                "soc_over_lb": row["sum_of_costs"] / lower if row["solved"] and lower else math.nan,
            }
        )
        if not row["solved"]:
            break
    return rows


def _git() -> str | None:
    from mrpp_bench.experiments.runner import git_commit

    return git_commit()


def _write_json(path: Path, data: Any) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8")


def benchmark(
    folder: str | Path,
    out: str | Path,
    solvers: Sequence[str] = ("lacam",),
    step: int = 10,
    max_agents: int | None = None,
    time_limit: float = 30.0,
    workers: int = 1,
    backend: str = "local",
    resume: bool = False,
    ray_address: str | None = None,
    progress: Callable[[str], None] | None = None,
    command: str = "",
) -> Path:
    """Run (or finish, ``resume``) the benchmark of ``folder`` into ``out``; see the module
    docstring. Returns ``out``.

    Raises:
        BenchmarkError: for unknown solvers, bad counts, a bad folder, or an ``out`` that
            holds other results (or these without ``resume``).
    """
    unknown = [s for s in solvers if s not in SOLVERS]
    if unknown:
        raise BenchmarkError(
            f"unknown solver(s) {', '.join(map(repr, unknown))}; choose from {', '.join(SOLVERS)}"
        )
    if not solvers:
        raise BenchmarkError("give at least one solver (--solvers lacam,pymapf_lacam)")
    if isinstance(step, bool) or not isinstance(step, int) or step < 1:
        raise BenchmarkError(f"step must be a whole number >= 1, got {step!r}")
    if not time_limit > 0:
        raise BenchmarkError(f"time_limit must be > 0 seconds, got {time_limit!r}")
    pairs = find_instances(folder)
    tasks = []
    for map_path, scen_path in pairs:
        counts = ramp(len(load_movingai_scen(scen_path)), step, max_agents)
        for solver in solvers:
            tasks.append(
                Task(str(map_path.resolve()), str(scen_path.resolve()), solver, counts, time_limit)
            )
    settings = {
        "folder": str(folder),  # as given: a results folder stays portable with its maps
        "solvers": list(solvers),
        "step": step,
        "max_agents": max_agents,
        "time_limit": time_limit,
    }
    out = Path(out)
    manifest_path = out / MANIFEST
    if manifest_path.is_file():
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        if not resume:
            raise BenchmarkError(
                f"{out} already holds benchmark results: add --resume to finish them, or "
                "pick another --out"
            )
        if manifest.get("settings") != settings:
            raise BenchmarkError(
                f"{out} holds a benchmark with other settings ({manifest.get('settings')}): "
                "resume with the same folder, solvers, step, max agents and time limit, or "
                "pick another --out"
            )
    elif out.exists() and any(out.iterdir()):
        raise BenchmarkError(f"{out} is not empty and holds no benchmark; pick another --out")
    else:
        manifest = {
            "settings": settings,
            "mrpp_bench": mrpp_bench.__version__,
            "git_commit": _git(),
            "command": command,
            "tasks": {},
            "wall_s": 0.0,
        }
        _write_json(manifest_path, manifest)
    done = set()
    for key, entry in manifest["tasks"].items():
        path = out / entry["file"]
        if path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == entry["sha256"]:
            done.add(key)
    todo = [task for task in tasks if task.key not in done]
    began = time.perf_counter()
    wall_before = float(manifest.get("wall_s", 0.0))

    def finished(task: Task, rows: list[dict[str, Any]]) -> None:
        path = out / TASK_DIR / f"{task.key}.json"
        _write_json(path, rows)
        manifest["tasks"][task.key] = {
            "file": f"{TASK_DIR}/{path.name}",
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "task": asdict(task),
        }
        manifest["wall_s"] = round(wall_before + time.perf_counter() - began, 1)
        _write_json(manifest_path, manifest)
        if progress is not None:
            last = rows[-1]
            solved = max((r["agents"] for r in rows if r["solved"]), default=0)
            progress(
                f"{len(manifest['tasks'])}/{len(tasks)} {task.key}: solved up to {solved} "
                f"agents ({'stopped at ' + str(last['agents']) if not last['solved'] else 'all'})"
            )

    from mrpp_bench.experiments.sweep import _run_pool, _run_ray

    if backend == "ray":
        _run_ray(todo, workers, ray_address, finished, task=run_task)
    elif backend != "local":
        raise BenchmarkError(f"unknown backend {backend!r}; use local or ray")
    elif workers == 1 or len(todo) <= 1:
        for task in todo:
            finished(task, run_task(task))
    else:
        _run_pool(todo, workers, finished, task=run_task)
    write_outputs(out)
    return out


def read_rows(out: str | Path) -> list[dict[str, Any]]:
    """Every finished task's rows of a results folder (files whose hash matches the
    manifest)."""
    out = Path(out)
    manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    rows = []
    for entry in manifest["tasks"].values():
        path = out / entry["file"]
        if path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == entry["sha256"]:
            rows.extend(json.loads(path.read_text(encoding="utf-8")))
    return rows


def success_table(
    rows: list[dict[str, Any]], counts: dict[str, tuple[int, ...]]
) -> dict[tuple[str, str], dict[int, float]]:
    """``(map, solver) -> {agents: share of the map's scenarios solved}``, a count after a
    scenario's first failure counting as failed (``counts``: each scenario's ramp)."""
    solved: dict[tuple[str, str, str], set[int]] = defaultdict(set)
    scens: dict[tuple[str, str], set[str]] = defaultdict(set)
    for row in rows:
        scens[(row["map"], row["solver"])].add(row["scen"])
        if row["solved"]:
            solved[(row["map"], row["solver"], row["scen"])].add(row["agents"])
    table = {}
    for (map_name, solver), names in scens.items():
        every = sorted({n for scen in names for n in counts.get(scen, ())})
        table[(map_name, solver)] = {
            n: sum(n in solved[(map_name, solver, scen)] for scen in names) / len(names)
            for n in every
        }
    return table


def write_outputs(out: str | Path) -> list[Path]:
    """``results.csv``, ``summary.md``, ``figures/success.png`` (with matplotlib) and
    ``README.md`` from a results folder."""
    out = Path(out)
    manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    rows = read_rows(out)
    counts = {
        Path(entry["task"]["scen_path"]).stem: tuple(entry["task"]["counts"])
        for entry in manifest["tasks"].values()
    }
    written = []
    columns = [
        "map", "scen", "solver", "agents", "solved", "runtime_s", "sum_of_costs",
        "lower_bound", "soc_over_lb", "makespan", "nodes", "reason",
    ]  # fmt: skip
    with atomic_output(out / "results.csv") as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in sorted(rows, key=lambda r: (r["map"], r["scen"], r["solver"], r["agents"])):
            writer.writerow(row)
    written.append(out / "results.csv")
    table = success_table(rows, counts)
    lines = [
        "| map | solver | largest solved (median over scens) | success at agents | "
        "SoC / LB (solved) | runtime s (median, max) |",
        "|---|---|---|---|---|---|",
    ]
    for (map_name, solver), shares in sorted(table.items()):
        mine = [r for r in rows if r["map"] == map_name and r["solver"] == solver]
        largest = defaultdict(int)
        for r in mine:
            if r["solved"]:
                largest[r["scen"]] = max(largest[r["scen"]], r["agents"])
        scens = {r["scen"] for r in mine}
        best = statistics.median([largest[s] for s in scens])
        ratios = [r["soc_over_lb"] for r in mine if r["solved"]]
        times = [r["runtime_s"] for r in mine if r["solved"]]
        shown = " ".join(f"{n}:{100 * v:.0f}%" for n, v in shares.items())
        ratio = f"{statistics.mean(ratios):.3f}" if ratios else "-"
        spent = f"{statistics.median(times):.3f}, {max(times):.3f}" if times else "-"
        lines.append(f"| {map_name} | {solver} | {best:g} | {shown} | {ratio} | {spent} |")
    settings = manifest["settings"]
    summary = (
        "# MovingAI benchmark: success against agents\n\n"
        f"Classical MAPF; first N entries of each scenario, N = {settings['step']}, "
        f"{2 * settings['step']}, ... until a solver's first failure on that scenario; "
        f"{settings['time_limit']:g} s per instance; every plan checked. Success at N: the "
        "share of a map's scenarios solved with N agents.\n\n" + "\n".join(lines) + "\n"
    )
    with atomic_output(out / "summary.md") as tmp:
        tmp.write_text(summary, encoding="utf-8")
    written.append(out / "summary.md")
    figure = _figure(table, out / "figures" / "success.png")
    if figure is not None:
        written.append(figure)
    readme = (
        "# MovingAI benchmark results\n\n"
        f"- command: `{manifest.get('command') or 'mrpp-bench movingai ...'}`\n"
        f"- mrpp-bench {manifest.get('mrpp_bench')}, commit {manifest.get('git_commit')}\n"
        f"- wall time: {manifest.get('wall_s', 0):.0f} s\n"
        f"- solvers: {', '.join(f'`{s}` ({SOLVERS[s]})' for s in settings['solvers'])}\n\n"
        "Files: `results.csv` (a row per instance played), `summary.md` (the table below), "
        "`figures/success.png`, `manifest.json` (settings and task files with their hashes; "
        "`--resume` finishes a run cut short).\n\n" + summary.split("\n\n", 2)[2]
    )
    with atomic_output(out / "README.md") as tmp:
        tmp.write_text(readme, encoding="utf-8")
    written.append(out / "README.md")
    return written


def _figure(table: dict[tuple[str, str], dict[int, float]], path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print(
            "mrpp-bench: no figure (needs matplotlib: pip install 'mrpp-bench[record]')",
            file=sys.stderr,
        )
        return None
    maps = sorted({m for m, _ in table})
    columns = min(3, len(maps))
    rows = math.ceil(len(maps) / columns)
    fig, axes = plt.subplots(
        rows, columns, figsize=(4 * columns, 3.2 * rows), squeeze=False, sharey=True
    )
    styles = ["-", "--", "-.", ":"]
    solvers = sorted({s for _, s in table})
    for k in range(len(maps), rows * columns):
        axes[k // columns][k % columns].axis("off")
    for k, map_name in enumerate(maps):
        ax = axes[k // columns][k % columns]
        for j, solver in enumerate(solvers):
            shares = table.get((map_name, solver))
            if shares:
                ax.plot(
                    list(shares), [100 * v for v in shares.values()],
                    styles[j % len(styles)], marker="o", markersize=3, label=solver,
                )  # fmt: skip
        ax.set_title(map_name, fontsize=9)
        ax.set_xlabel("agents")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
        if k % columns == 0:
            ax.set_ylabel("success (%)")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def write_scen(path: str | Path, map_name: str, height: int, width: int, starts, goals) -> Path:
    """Write a MovingAI ``.scen`` (``version 1``; x is the column, y the row; buckets of 10;
    the optimal-length column is 0: the runner computes its own 4-connected bounds)."""
    starts = np.asarray(starts, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64)
    lines = ["version 1"]
    for k, (s, g) in enumerate(zip(starts.tolist(), goals.tolist(), strict=True)):
        lines.append(f"{k // 10}\t{map_name}\t{width}\t{height}\t{s[1]}\t{s[0]}\t{g[1]}\t{g[0]}\t0")
    path = Path(path)
    with atomic_output(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
