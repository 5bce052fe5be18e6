"""Draw the README's learning-curve figure: shared against per-robot Q networks on PaperStatic.

Each run folder holds the ``episodes.csv`` and ``eval.csv`` that ``mrpp-bench train`` writes.

Usage:
    python docs/learning_curves.py --shared RUN [RUN ...] --per-robot RUN [RUN ...]
        [-o docs/figures/learning-curves-static.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mrpp_bench.recording.figures import draw_curve_comparison


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", nargs="+", type=Path, required=True)
    parser.add_argument("--per-robot", nargs="+", type=Path, required=True)
    parser.add_argument(
        "-o", "--out", type=Path, default=Path("docs/figures/learning-curves-static.png")
    )
    parser.add_argument("--title", default="mrpp/PaperStatic-v0: shared Q against one Q per robot")
    args = parser.parse_args()
    for run in [*args.shared, *args.per_robot]:
        if not (run / "episodes.csv").is_file():
            raise SystemExit(f"{run} has no episodes.csv: give folders written by mrpp-bench train")
    draw_curve_comparison(
        args.out, {"shared": args.shared, "per robot": args.per_robot}, args.title
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
