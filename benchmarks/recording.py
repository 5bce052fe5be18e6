"""Recording cost: writing a 1000-step, 4-robot episode (with its search area) to a Rerun file,
against running that episode with A*, and against logging the same data row by row.

The episode: a serpentine 41x52 MovingAI map whose corridors make every robot's path about 1060
steps, four robots starting in the bottom corridor with the goal in the top-right corner, local
view, ``max_steps=1000`` (so exactly 1000 steps). Medians of 5.

Usage:
    python benchmarks/recording.py
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import rerun as rr

import mrpp_bench
from mrpp_bench.baselines import make_policy
from mrpp_bench.core.metrics import search_area_by_step
from mrpp_bench.experiments.runner import run_episode
from mrpp_bench.recording.rerun_recording import (
    APPLICATION_ID,
    recording_id,
    write_recording,
)

HEIGHT, WIDTH, STEPS, RUNS = 41, 52, 1000, 5


def serpentine_files(folder: Path) -> tuple[Path, Path]:
    rows = []
    for r in range(HEIGHT):
        if r % 2 == 0:
            rows.append("." * WIDTH)
        else:
            gap = WIDTH - 1 if (r // 2) % 2 == 0 else 0  # alternate the gap's side
            rows.append("".join("." if c == gap else "@" for c in range(WIDTH)))
    map_path = folder / "serpentine.map"
    map_path.write_text(
        f"type octile\nheight {HEIGHT}\nwidth {WIDTH}\nmap\n" + "\n".join(rows) + "\n"
    )
    scen = ["version 1"]
    for k in range(4):  # starts (x=k, y=bottom row), goal (x=W-1, y=0)
        scen.append(f"0\tserpentine.map\t{WIDTH}\t{HEIGHT}\t{k}\t{HEIGHT - 1}\t{WIDTH - 1}\t0\t0")
    scen_path = folder / "serpentine.map.scen"
    scen_path.write_text("\n".join(scen) + "\n")
    return map_path, scen_path


def log_row_by_row(path: Path, env_id: str, seed: int, obstacles: np.ndarray, trace) -> None:
    """The same entities as ``write_recording``, one ``log`` call per step and entity."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(env_id, seed))
    rec.save(str(path))
    rec.log("/map", rr.SegmentationImage(obstacles.astype(np.uint8)), static=True)
    new_by_step = search_area_by_step(trace)
    mask = np.zeros(obstacles.shape, dtype=np.uint8)
    for t in range(trace.length + 1):
        rec.set_time("step", sequence=t)
        for agent, robot in trace.robots.items():
            if t < len(robot.cells):
                r, c = robot.cells[t]
                rec.log(f"/astar/robots/{agent}", rr.Points2D([[c + 0.5, r + 0.5]], labels=agent))
                if t:
                    (r0, c0) = robot.cells[t - 1]
                    rec.log(
                        f"/astar/paths/{agent}",
                        rr.LineStrips2D([[[c0 + 0.5, r0 + 0.5], [c + 0.5, r + 0.5]]]),
                    )
            if 0 < t <= len(robot.rewards):
                rec.log(f"/astar/reward/{agent}", rr.Scalars(robot.rewards[t - 1]))
        cells = new_by_step[t]
        rec.log(
            "/astar/search/new",
            rr.Boxes2D(centers=cells[:, ::-1] + 0.5, half_sizes=np.full((len(cells), 2), 0.5)),
        )
        if len(cells):
            mask[cells[:, 0], cells[:, 1]] = 1
            rec.log("/astar/search/mask", rr.SegmentationImage(mask))
    rec.flush()
    rec.disconnect()


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        map_path, scen_path = serpentine_files(folder)
        env_id = "mrpp/MovingAI-v0"

        def make():
            return mrpp_bench.make(
                env_id, map_path=str(map_path), scen_path=str(scen_path), max_steps=STEPS
            )

        run_episode(make(), make_policy("astar"), 0)  # compile / warm caches
        run_s, keep_s, write_s, rows_s = [], [], [], []
        for k in range(RUNS):
            env = make()
            t0 = time.perf_counter()
            run_episode(env, make_policy("astar"), 0)
            run_s.append(time.perf_counter() - t0)
            env = make()
            t0 = time.perf_counter()
            result = run_episode(env, make_policy("astar"), 0, keep_world=True)
            keep_s.append(time.perf_counter() - t0)
            obstacles = env.state()[0] > 0
            assert result.trace.length == STEPS and len(result.trace.robots) == 4
            t0 = time.perf_counter()
            write_recording(folder / f"b{k}.rrd", env_id, 0, obstacles, {"astar": result.trace})
            write_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            log_row_by_row(folder / f"r{k}.rrd", env_id, 0, obstacles, result.trace)
            rows_s.append(time.perf_counter() - t0)
        run_ms = statistics.median(run_s) * 1e3
        keep_ms = statistics.median(keep_s) * 1e3
        write_ms = statistics.median(write_s) * 1e3
        rows_ms = statistics.median(rows_s) * 1e3
        print(f"episode: {STEPS} steps, 4 robots, A*, search range {result.episode.search_range}")
        print(f"{'run the episode with A*':<44}{run_ms:>10.1f} ms")
        print(f"{'run it keeping the world for the recording':<44}{keep_ms:>10.1f} ms")
        print(f"{'write the recording (send_columns)':<44}{write_ms:>10.1f} ms")
        print(f"{'write the same data row by row (log)':<44}{rows_ms:>10.1f} ms")
        print(
            f"recording / episode: {write_ms / run_ms:.2f}x   row-by-row / batched: "
            f"{rows_ms / write_ms:.1f}x"
        )


if __name__ == "__main__":
    main()
