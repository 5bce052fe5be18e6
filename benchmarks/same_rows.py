"""Rows of eight sweep chunks, to check that a speed-up changed no row: run it at the old commit
and at the new one, then compare (timing columns aside, NaN equal to NaN).

    git worktree add /tmp/before OLD_COMMIT
    cd /tmp/before && PYTHONPATH=/tmp/before python $REPO/benchmarks/same_rows.py write /tmp/rb
    python benchmarks/same_rows.py write /tmp/rows_after
    python benchmarks/same_rows.py compare /tmp/rb /tmp/rows_after

Each case is one chunk as a sweep's worker plays it (maps 7-14, 12 runs each: 96 episodes):
A*; D* Lite on PaperDynamic and on a Moving id; the shared DQN checkpoints, static and
dynamic; the demo checkpoints behind the shield and with epsilon 0.05; the Moving demo.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pyarrow.parquet as pq

from mrpp_bench.experiments.sweep import Chunk, run_chunk

ROOT = Path(__file__).resolve().parents[1]
GUIDANCE = (("guidance", "cost_to_go"),)
CASES = [
    ("astar", "mrpp/PaperStatic-v0", "astar", ()),
    ("dstar", "mrpp/PaperDynamic-v0", "dstar_lite", ()),
    ("dstar_moving", "mrpp/Moving-32x32-16r-v0", "dstar_lite", ()),
    ("dqn_static", "mrpp/PaperStatic-v0", "paper_static_shared.pt", ()),
    ("dqn_dynamic", "mrpp/PaperDynamic-v0", "paper_dynamic_shared.pt", ()),
    ("demo_static", "mrpp/PaperStatic-v0", "paper_static_demo.pt@shield=pibt", GUIDANCE),
    ("demo_dynamic", "mrpp/PaperDynamic-v0", "paper_dynamic_demo.pt@eps=0.05", GUIDANCE),
    ("dqn_moving", "mrpp/Moving-32x32-16r-v0", "moving_32x32_16r_demo.pt", GUIDANCE),
]
TIMING = ("decision_ms", "solver_ms")


def write(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, env_id, method, overrides in CASES:
        spec = method if ".pt" not in method else f"dqn:{ROOT / 'checkpoints'}/{method}"
        table = run_chunk(Chunk(0, env_id, overrides, name, spec, 7, 0, 8, 12))
        table = table.drop_columns([c for c in table.column_names if c.endswith(TIMING)])
        pq.write_table(table.replace_schema_metadata(None), out / f"{name}.parquet")
        print(f"{name}: {table.num_rows} rows")


def _same(a: object, b: object) -> bool:
    nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    return a == b or nan


def compare(before: Path, after: Path) -> bool:
    ok = True
    for name, *_ in CASES:
        a, b = pq.read_table(before / f"{name}.parquet"), pq.read_table(after / f"{name}.parquet")
        bad = ["rows"] if a.num_rows != b.num_rows else []
        bad += [
            c
            for c in a.column_names
            if not bad
            and (
                c not in b.column_names
                or not all(
                    _same(x, y) for x, y in zip(a[c].to_pylist(), b[c].to_pylist(), strict=True)
                )
            )
        ]
        same = not bad and a.schema == b.schema
        ok &= same
        print(f"{name}: {a.num_rows} rows, " + ("identical" if same else f"DIFFERENT: {bad}"))
    return ok


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("write").add_argument("out", type=Path)
    cmp = sub.add_parser("compare")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    args = parser.parse_args()
    if args.command == "write":
        write(args.out)
    else:
        sys.exit(0 if compare(args.before, args.after) else 1)


if __name__ == "__main__":
    main()
