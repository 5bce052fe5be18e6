"""Classical MAPF at the field's scale: the compiled LaCAM against pymapf's LaCAM and lacam3.

For each map family (MovingAI files given with ``--movingai DIR``, else generated maps written
in the format: random 32x32 20%, random 64x64 20%, 64x64 rooms, a 32x32 maze with corridors 2
wide, a 63x161 warehouse, a 256x256 city-like map of blocks), scenarios of up to 1000 random
start/goal pairs; each solver plays the first N entries for N on a ramp until its first failure
(``mrpp-bench movingai``'s runner: every plan checked, sum of costs from the plan). Reported:

- the largest N solved per map and solver, and the first N at which pymapf's LaCAM fails;
- on every instance pymapf's LaCAM solves (its 30 s), whether ours solves it and the median
  ratio of their times;
- with ``--lacam3 BUILD/main`` (lacam3 built from a fetched mirror, ``../shared/notes/mapf.md``):
  lacam3's first solution (``--no-star --no-multi-thread``) on the same instances, side by side;
- PIBT's step time at 1000 robots (one-shot, and the online method's ``act`` through the env).

    python benchmarks/mapf_classical.py --out runs/mapf_classical [--lacam3 /tmp/lacam3/build/main]
    python benchmarks/mapf_classical.py --maps random-32-32-20 --scens 1 --skip-pymapf  # quick
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from mrpp_bench.core.maps import (
    GridMap,
    keep_largest_component,
    load_movingai_scen,
    maze_map,
    random_blocks_map,
    rooms_map,
    save_movingai_map,
    warehouse_map,
)
from mrpp_bench.experiments.movingai import benchmark, find_instances, read_rows, write_scen


def generated_maps(rng: np.random.Generator) -> dict[str, GridMap]:
    """MovingAI-like maps of each family, drawn from ``rng``."""
    return {
        "random-32-32-20": GridMap(rng.random((32, 32)) < 0.2),
        "random-64-64-20": GridMap(rng.random((64, 64)) < 0.2),
        "room-64-64-8": rooms_map(rng, 64, 64, room_size=7),
        "maze-32-32-2": maze_map(rng, 32, 32, corridor_width=2),
        "warehouse-63-161": warehouse_map(rng, 63, 161, shelf_length=10, aisle_width=2),
        "city-256-256": random_blocks_map(rng, 256, 256, 500, 500, 3, 14),
    }


def write_folder(folder: Path, names: list[str] | None, scens: int, agents: int, seed: int):
    rng = np.random.default_rng(seed)
    for name, grid in generated_maps(rng).items():
        if names and name not in names:
            continue
        grid = keep_largest_component(grid)
        save_movingai_map(grid, folder / f"{name}.map")
        free = np.argwhere(~grid.obstacles)
        n = min(agents, len(free))
        for k in range(scens):
            starts = free[rng.choice(len(free), n, replace=False)]
            goals = free[rng.choice(len(free), n, replace=False)]
            height, width = grid.obstacles.shape
            scen = folder / f"{name}-random-{k + 1}.scen"
            write_scen(scen, f"{name}.map", width, height, starts, goals)


def lacam3(binary: str, map_path: Path, scen_path: Path, n: int, limit: float) -> dict:
    """lacam3's first solution, one thread: ``solved``, ``runtime_s``, ``soc``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.txt"
        cmd = [binary, "-m", str(map_path), "-i", str(scen_path), "-N", str(n)]
        cmd += ["-t", str(limit), "--no-star", "--no-multi-thread", "-o", str(out), "-v", "0"]
        subprocess.run(cmd, capture_output=True, timeout=limit + 60, check=False)
        text = out.read_text() if out.is_file() else ""
    fields = dict(re.findall(r"^(\w+)=(.*)$", text, flags=re.M))
    solved = fields.get("solved") == "1"
    return {
        "solved": solved,
        "runtime_s": float(fields.get("comp_time", "nan")) / 1000.0,
        "soc": int(fields["soc"]) if solved and "soc" in fields else None,
    }


def pibt_step_times(robots: int = 1000) -> dict:
    """PIBT's time a step at ``robots`` robots on a 64x64 map of density 0.2: one-shot (the
    compiled loop) and the online method (``pibt``'s ``act``, through the env)."""
    import mrpp_bench
    from mrpp_bench.baselines.classical import pibt_classical, warm_kernels
    from mrpp_bench.baselines.policies import make_policy

    warm_kernels()
    rng = np.random.default_rng(0)
    grid = keep_largest_component(GridMap(rng.random((64, 64)) < 0.2))
    free = np.argwhere(~grid.obstacles)
    starts = free[rng.choice(len(free), robots, replace=False)]
    goals = free[rng.choice(len(free), robots, replace=False)]
    plan = pibt_classical(grid.obstacles, starts, goals, max_steps=2000)
    one_shot_ms = 1e3 * plan.runtime_s / max(len(plan.paths) - 1, 1)
    text = "\n".join("".join("#" if v else "." for v in row) for row in grid.obstacles)
    env = mrpp_bench.make(
        "mrpp/Random-16x16-4r-v0",
        map_kind="ascii",
        map_text=text,
        num_robots=robots,
        on_goal="nothing",
        max_steps=200,
    )
    env.unwrapped._scen_cells = (starts, goals)
    _, infos = env.reset(seed=0)
    policy = make_policy("pibt")
    policy.reset(env, {}, infos, seed=0)
    act, step = [], []
    obs = {}
    for _ in range(50):
        if not env.agents:
            break
        begin = time.perf_counter()
        actions = policy.act(obs, infos)
        act.append(time.perf_counter() - begin)
        begin = time.perf_counter()
        obs, _, _, _, infos = env.step(actions)
        step.append(time.perf_counter() - begin)
    return {
        "robots": robots,
        "one_shot_ms_per_step": one_shot_ms,
        "one_shot_solved": plan.solved,
        "online_act_ms": 1e3 * statistics.median(act),
        "env_step_ms": 1e3 * statistics.median(step),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--movingai", default=None, help="a folder of MovingAI .map/.scen files")
    parser.add_argument("--out", default="runs/mapf_classical")
    parser.add_argument("--maps", default=None, help="comma-separated generated map names")
    parser.add_argument("--scens", type=int, default=2, help="scenarios per generated map")
    parser.add_argument("--agents", type=int, default=1000, help="entries per scenario")
    parser.add_argument("--step", type=int, default=50, help="ramp step for ours and lacam3")
    parser.add_argument("--pymapf-step", type=int, default=25, help="ramp step for pymapf")
    parser.add_argument("--time-limit", type=float, default=10.0, help="ours and lacam3 (s)")
    parser.add_argument("--pymapf-limit", type=float, default=30.0, help="pymapf's LaCAM (s)")
    parser.add_argument("--lacam3", default=None, help="lacam3's built main binary")
    parser.add_argument("--skip-pymapf", action="store_true")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    folder = Path(args.movingai) if args.movingai else out / "maps"
    if not args.movingai and not any(folder.glob("*.scen")):
        folder.mkdir(parents=True, exist_ok=True)
        names = args.maps.split(",") if args.maps else None
        write_folder(folder, names, args.scens, args.agents, seed=0)
    common = {"workers": args.workers, "resume": True}
    benchmark(folder, out / "ours", ("lacam",), args.step, None, args.time_limit, **common)
    ours = read_rows(out / "ours")
    report: dict = {"ours": ours}
    if not args.skip_pymapf:
        benchmark(
            folder, out / "pymapf", ("pymapf_lacam",), args.pymapf_step, None,
            args.pymapf_limit, **common,
        )  # fmt: skip
        # Ours on exactly the instances of pymapf's ramp (its step), for the paired times.
        benchmark(
            folder, out / "ours_pymapf_ramp", ("lacam",), args.pymapf_step, None,
            args.time_limit, **common,
        )  # fmt: skip
        report["pymapf"] = read_rows(out / "pymapf")
        report["ours_pymapf_ramp"] = read_rows(out / "ours_pymapf_ramp")
    if args.lacam3:
        rows = []
        for map_path, scen_path in find_instances(folder):
            entries = len(load_movingai_scen(scen_path))
            for n in range(args.step, entries + 1, args.step):
                found = lacam3(args.lacam3, map_path, scen_path, n, args.time_limit)
                rows.append({"map": map_path.stem, "scen": scen_path.stem, "agents": n, **found})
                print("lacam3", map_path.stem, scen_path.stem, n, found, flush=True)
                if not found["solved"]:
                    break
        report["lacam3"] = rows
    report["pibt_step"] = pibt_step_times(1000)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    print_summary(report)


def _largest(rows: list[dict], map_name: str) -> dict[str, int]:
    best: dict[str, int] = {}
    for r in rows:
        if r["map"] == map_name:
            best.setdefault(r["scen"], 0)
            if r["solved"]:
                best[r["scen"]] = max(best[r["scen"]], r["agents"])
    return best


def print_summary(report: dict) -> None:
    maps = sorted({r["map"] for r in report["ours"]})
    print("\n| map | ours: largest N solved (per scen) | pymapf LaCAM: largest / first failed "
          "| ours / pymapf time (median, same instances) | lacam3: largest N | ours / lacam3 "
          "time (median, both solved) |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for name in maps:
        ours = _largest(report["ours"], name)
        cell_py, cell_ratio, cell_l3, cell_l3r = "-", "-", "-", "-"
        if "pymapf" in report:
            py = [r for r in report["pymapf"] if r["map"] == name]
            largest = _largest(py, name)
            failed = {r["scen"]: r["agents"] for r in py if not r["solved"]}
            cell_py = ", ".join(f"{largest[s]} / {failed.get(s, '-')}" for s in sorted(largest))
            mine = {(r["scen"], r["agents"]): r for r in report["ours_pymapf_ramp"]}
            ratios, missed = [], 0
            for r in py:
                if r["solved"]:
                    other = mine.get((r["scen"], r["agents"]))
                    if other is None or not other["solved"]:
                        missed += 1
                    else:
                        ratios.append(r["runtime_s"] / max(other["runtime_s"], 1e-6))
            if ratios:
                cell_ratio = f"{statistics.median(ratios):.0f}x faster ({len(ratios)} inst."
                cell_ratio += f", {missed} missed)"
        if "lacam3" in report:
            l3 = [r for r in report["lacam3"] if r["map"] == name]
            cell_l3 = ", ".join(str(v) for _, v in sorted(_largest(l3, name).items()))
            mine = {(r["scen"], r["agents"]): r for r in report["ours"]}
            ratios = [
                mine[(r["scen"], r["agents"])]["runtime_s"] / max(r["runtime_s"], 1e-4)
                for r in l3
                if r["solved"] and mine.get((r["scen"], r["agents"]), {}).get("solved")
            ]
            if ratios:
                cell_l3r = f"{statistics.median(ratios):.2f} ({len(ratios)} inst.)"
        shown = ", ".join(str(v) for _, v in sorted(ours.items()))
        print(f"| {name} | {shown} | {cell_py} | {cell_ratio} | {cell_l3} | {cell_l3r} |")
    print("\npibt at 1000 robots:", report["pibt_step"])


if __name__ == "__main__":
    main()
