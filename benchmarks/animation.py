"""Animated GIF speed: seconds to write ``record -o NAME.gif`` of one played episode.

Plays one seeded episode per method (``run_methods``, as ``mrpp-bench record`` does; not
timed), then times ``write_animation`` (the frames composed from the ``rgb_array`` panels, the
legend drawn once, Pillow's GIF writer) over a few repeats and reports the median.

    python benchmarks/animation.py
    python benchmarks/animation.py --env mrpp/Rooms-33x33-64r-v0 --methods astar pibt --every 1
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from PIL import Image

import mrpp_bench
from mrpp_bench.experiments.runner import run_methods
from mrpp_bench.recording.animation import write_animation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="mrpp/MazeMoving-31x31-32r-v0")
    parser.add_argument("--methods", nargs="+", default=["astar", "pibt"])
    parser.add_argument("--every", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    obstacles, results = run_methods(args.env, 0, args.methods)
    traces = {m: r.trace for m, r in results.items()}
    on_goal = mrpp_bench.make(args.env).config.on_goal
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "episode.gif"
        for _ in range(args.repeats):
            start = time.perf_counter()
            write_animation(out, args.env, obstacles, traces, on_goal, every=args.every)
            times.append(time.perf_counter() - start)
        with Image.open(out) as gif:
            frames, size = gif.n_frames, gif.size
        kib = out.stat().st_size / 1024
    steps = max(t.length for t in traces.values())
    print(
        f"{args.env}, {' and '.join(args.methods)}, {steps} steps, every {args.every}: "
        f"{frames} frames of {size[0]}x{size[1]}, {kib:.0f} KiB; write_animation median "
        f"{statistics.median(times):.2f} s over {args.repeats}"
    )


if __name__ == "__main__":
    main()
