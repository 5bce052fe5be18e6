"""``mrpp-bench report DIR``: the study's tables from a sweep's results, with 95% intervals.

For every env of the sweep: a table of every method (success, robots home, path ratio,
makespan, search range, collisions, decision time). Where the experiment pairs a planner with
a learned method (``[report]``), the study's tables from the paired (map seed, run) episodes:
on envs without moving obstacles Tables 1-3 (search range and mean robot path per situation,
how often each situation occurs), on envs with moving obstacles Tables 4-5 (search range in
episodes where the planner bypassed once / twice or more, and its min / max / mean), each
beside the study's published numbers (labelled as the study's). Intervals are 95%: rates with
the Wilson score interval, means +- 1.96 standard errors (normal approximation); collisions,
heavy-tailed, also as median / 95th percentile / max per episode. A partial
results folder is reported as far as it goes, with how complete it is.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from mrpp_bench.core.config import OBSERVATION_ONLY
from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.metrics import situation_classes
from mrpp_bench.experiments.stats import Estimate, Tail
from mrpp_bench.experiments.sweep import read_results

#: The 2019 study's published numbers (README, "The 2019 study"): (A* or D*, learned) per row.
STUDY_TABLE1 = {1: (258, 155), 2: (83, 67), 3: (69, 69), 4: (120, 101)}
STUDY_TABLE2 = {1: (35, 36), 2: (28, 30), 3: (30, 31), 4: (32, 32)}
STUDY_TABLE3 = {1: 3262, 2: 1556, 3: 102, 4: 80}
STUDY_TABLE4 = {1: (84, 65), 2: (126, 83)}
STUDY_TABLE5 = {"min": (66, 66), "max": (294, 237), "mean": (188, 141)}
#: The rule of each class (``core.metrics.situation_classes``), with the study's own description.
SITUATIONS = {
    1: "mean paths differ, learned search range < 90% of the planner's (study: clearly smaller, "
    "path longer)",
    2: "mean paths differ, learned search range >= 90% of the planner's (study: similar, path a "
    "little longer)",
    3: "no obstacles",
    4: "same mean path (study: search range similar, path the same)",
}
EPISODE_KEY = ("env_id", "config_hash", "map_seed", "run")
#: The kinds of collision an episode counts (``episode_collisions_<kind>``).
COLLISION_KINDS = ("wall", "obstacle", "robot")
#: The result columns a report reads (a full sweep has millions of rows: read no more).
REPORT_COLUMNS = [
    "method",
    *EPISODE_KEY,
    "reached",
    "path_ratio",
    "steps",
    "decision_ms",
    "success",
    "makespan",
    "search_range",
    "mean_path_length",
    "episode_bypasses",
    "episode_collisions_wall",
    "episode_collisions_obstacle",
    "episode_collisions_robot",
    "map_static_cells",
    "sum_of_costs",
    "soc_over_lb",
    "solver_solved",
    "solver_ms",
    "solver_planned_soc",
    "throughput",
    "goals_per_robot",
    "service_time",
    "service_lb",
    "service_time_all",
    "service_lb_all",
    "open_goals",
    "open_age",
    "robots_no_goal",
    "throughput_min_window",
]
#: The label of the optimal solver whose plans give ``soc_over_optimal``.
OPTIMAL_METHOD = "cbs"


def episode_table(rows: pa.Table) -> dict[str, np.ndarray]:
    """One entry per (env, config, method, map seed, run): the episode columns as arrays
    (numbers as float arrays with NaN for missing values, text as object arrays)."""
    keys = ["method", *EPISODE_KEY]
    indexed = rows.append_column("_row", pa.array(np.arange(rows.num_rows, dtype=np.int64)))
    first = indexed.group_by(keys, use_threads=False).aggregate([("_row", "min")])
    index = np.sort(first["_row_min"].to_numpy())
    picked = rows.take(pa.array(index))
    return {c: _array(picked[c]) for c in picked.column_names}


def _array(column: pa.ChunkedArray) -> np.ndarray:
    kind = column.type
    if pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_boolean(kind):
        return np.asarray(column.cast(pa.float64()).to_numpy(zero_copy_only=False), dtype=float)
    if pa.types.is_null(kind):
        return np.full(len(column), np.nan)
    return np.asarray(column.to_numpy(zero_copy_only=False), dtype=object)


def _numeric(values: np.ndarray) -> np.ndarray:
    if values.dtype != object:
        return values.astype(float)
    return np.array([math.nan if v is None else v for v in values], dtype=float)


def paired_episodes(
    episodes: dict[str, np.ndarray], env_id: str, config_hash: str, planner: str, learned: str
) -> dict[str, np.ndarray]:
    """The (map seed, run) episodes both methods played on one env, aligned, with their
    situation class: ``{"planner_<col>", "learned_<col>", "situation", "has_obstacles"}``."""
    on_env = (episodes["env_id"] == env_id) & (episodes["config_hash"] == config_hash)
    sides = {}
    for side, method in (("planner", planner), ("learned", learned)):
        mask = on_env & (episodes["method"] == method)
        keys = list(zip(episodes["map_seed"][mask], episodes["run"][mask], strict=True))
        sides[side] = {k: i for k, i in zip(keys, np.flatnonzero(mask), strict=True)}
    common = sorted(set(sides["planner"]) & set(sides["learned"]))
    out: dict[str, np.ndarray] = {}
    for side in ("planner", "learned"):
        idx = np.array([sides[side][k] for k in common], dtype=np.int64)
        for column in ("search_range", "mean_path_length", "episode_bypasses", "success"):
            out[f"{side}_{column}"] = _numeric(episodes[column][idx]) if len(idx) else np.zeros(0)
        if side == "planner":
            cells = _numeric(episodes["map_static_cells"][idx]) if len(idx) else np.zeros(0)
            out["has_obstacles"] = cells > 0
    out["situation"] = situation_classes(
        out["has_obstacles"],
        out["learned_mean_path_length"],
        out["planner_mean_path_length"],
        out["learned_search_range"],
        out["planner_search_range"],
    )
    return out


def situation_tables(pairs: dict[str, np.ndarray]) -> dict[int, dict[str, Any]]:
    """Tables 1-3 per situation: count, share, and planner / learned search range and mean
    robot path (over robots home; episodes where none arrived are left out of the path)."""
    tables = {}
    total = len(pairs["situation"])
    for s in SITUATIONS:
        mask = pairs["situation"] == s
        tables[s] = {
            "count": int(mask.sum()),
            "share": float(mask.sum() / total) if total else math.nan,
            "planner_range": Estimate.of(pairs["planner_search_range"][mask]),
            "learned_range": Estimate.of(pairs["learned_search_range"][mask]),
            "planner_path": Estimate.of(pairs["planner_mean_path_length"][mask]),
            "learned_path": Estimate.of(pairs["learned_mean_path_length"][mask]),
        }
    return tables


def bypass_tables(pairs: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Tables 4-5: search range in episodes where the planner bypassed once (``1``) and twice
    or more (``2``), and min / max / mean over every paired episode."""
    bypasses = pairs["planner_episode_bypasses"]
    table4 = {}
    for row, mask in ((1, bypasses == 1), (2, bypasses >= 2)):
        table4[row] = {
            "count": int(mask.sum()),
            "planner_range": Estimate.of(pairs["planner_search_range"][mask]),
            "learned_range": Estimate.of(pairs["learned_search_range"][mask]),
        }
    table5 = {}
    for side in ("planner", "learned"):
        values = pairs[f"{side}_search_range"]
        has = len(values) > 0
        table5[side] = {
            "min": float(values.min()) if has else math.nan,
            "max": float(values.max()) if has else math.nan,
            "mean": Estimate.of(values),
        }
    return {"table4": table4, "table5": table5}


def method_table(
    rows: pa.Table,
    episodes: dict[str, np.ndarray],
    env_id: str,
    config_hash: str,
    order: list[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per method on one env: episodes, success (CSR), robots home (ISR), path ratio (arrived),
    makespan, sum of costs, over the lower bound and over the optimum (where ``cbs`` found
    it for the same episode), search range, collisions per episode by kind (mean, and
    ``collisions_<kind>_tail``: median, 95th percentile, max), a joint solver's
    plans found and time per instance, decision time per robot-step."""
    on_env = (episodes["env_id"] == env_id) & (episodes["config_hash"] == config_hash)
    optimum = _optimum_by_episode(episodes, on_env)
    # Robot rows of this env and config, filtered in Arrow (a full sweep has millions).
    mask = pc.and_(pc.equal(rows["env_id"], env_id), pc.equal(rows["config_hash"], config_hash))
    robots = rows.select(
        ["method", "reached", "path_ratio", "steps", "decision_ms", "map_seed", "run"]
    ).filter(mask)
    robot_method = _array(robots["method"])
    # Robot-level intervals are clustered by episode: the robots of one episode share its map,
    # starts and traffic (mrpp_bench.experiments.stats).
    episode_of = np.array(
        [
            f"{m}/{r}"
            for m, r in zip(_array(robots["map_seed"]), _array(robots["run"]), strict=True)
        ],
        dtype=object,
    )
    reached = _array(robots["reached"])
    ratio = _array(robots["path_ratio"])
    steps = _array(robots["steps"])
    decision = _array(robots["decision_ms"])
    table = {}
    for method in order or dict.fromkeys(episodes["method"][on_env]):
        if not (on_env & (episodes["method"] == method)).any():
            continue
        e = on_env & (episodes["method"] == method)
        r = robot_method == method
        table[method] = {
            "episodes": int(e.sum()),
            "success": Estimate.of_rate(_numeric(episodes["success"][e])),
            "reached": Estimate.of_rate(reached[r], episode_of[r]),
            "path_ratio": Estimate.of(ratio[r & (reached > 0)], episode_of[r & (reached > 0)]),
            "makespan": Estimate.of(_numeric(episodes["makespan"][e])),
            "search_range": Estimate.of(_numeric(episodes["search_range"][e])),
            "collisions_wall": Estimate.of(_numeric(episodes["episode_collisions_wall"][e])),
            "collisions_obstacle": Estimate.of(
                _numeric(episodes["episode_collisions_obstacle"][e])
            ),
            "collisions_robot": Estimate.of(_numeric(episodes["episode_collisions_robot"][e])),
            **{
                f"collisions_{kind}_tail": Tail.of(
                    _numeric(episodes[f"episode_collisions_{kind}"][e])
                )
                for kind in COLLISION_KINDS
            },
            "decision_ms_per_step": float(decision[r].sum() / max(steps[r].sum(), 1)),
            "sum_of_costs": Estimate.of(_column(episodes, "sum_of_costs")[e]),
            "soc_over_lb": Estimate.of(_column(episodes, "soc_over_lb")[e]),
            "soc_over_optimal": Estimate.of(
                _column(episodes, "sum_of_costs")[e] / _optimum_of(episodes, e, optimum)
            ),
            "plan_found": Estimate.of_rate(_column(episodes, "solver_solved")[e]),
            "solver_ms": Estimate.of(_column(episodes, "solver_ms")[e]),
            # Lifelong (on_goal="next") episodes; NaN for the others.
            "throughput": Estimate.of(_column(episodes, "throughput")[e]),
            "goals_per_robot": Estimate.of(_column(episodes, "goals_per_robot")[e]),
            "service_time": Estimate.of(_column(episodes, "service_time")[e]),
            "service_lb": Estimate.of(_column(episodes, "service_lb")[e]),
            "service_over_lb": Estimate.of(
                _column(episodes, "service_time")[e] / _column(episodes, "service_lb")[e]
            ),
            "service_time_all": Estimate.of(_column(episodes, "service_time_all")[e]),
            "service_all_over_lb": Estimate.of(
                _column(episodes, "service_time_all")[e] / _column(episodes, "service_lb_all")[e]
            ),
            "open_age": Estimate.of(_column(episodes, "open_age")[e]),
            "robots_no_goal": Estimate.of(_column(episodes, "robots_no_goal")[e]),
            "throughput_min_window": Estimate.of(_column(episodes, "throughput_min_window")[e]),
        }
    return table


def is_lifelong(table: dict[str, dict[str, Any]]) -> bool:
    """Whether a ``method_table`` is of a lifelong env (its episodes have a throughput)."""
    return any(t["throughput"].n > 0 for t in table.values())


def _column(episodes: dict[str, np.ndarray], name: str) -> np.ndarray:
    """An episode column as floats; all NaN where the results predate it."""
    if name not in episodes:
        return np.full(len(episodes["method"]), np.nan)
    return _numeric(episodes[name])


def _optimum_by_episode(episodes: dict[str, np.ndarray], on_env: np.ndarray) -> dict:
    """``{(map_seed, run): optimal sum of costs}`` where the optimal solver found a plan."""
    optimal = (
        on_env
        & (episodes["method"] == OPTIMAL_METHOD)
        & (_column(episodes, "solver_solved") == 1.0)
    )
    planned = _column(episodes, "solver_planned_soc")
    return {
        (episodes["map_seed"][i], episodes["run"][i]): planned[i] for i in np.flatnonzero(optimal)
    }


def _optimum_of(episodes: dict[str, np.ndarray], e: np.ndarray, optimum: dict) -> np.ndarray:
    return np.array(
        [
            optimum.get((episodes["map_seed"][i], episodes["run"][i]), math.nan)
            for i in np.flatnonzero(e)
        ],
        dtype=float,
    )


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def write_report(out: str | Path) -> Path:
    """Write ``out/report.md`` and its figures (``out/figures/*.png``); returns the report.

    Raises:
        FileNotFoundError: if ``out`` holds no sweep.
    """
    out = Path(out)
    rows, manifest = read_results(out, columns=REPORT_COLUMNS)
    lines = _header(manifest, out)
    figures: list[Path] = []
    if rows.num_rows == 0:
        lines.append("No chunk has finished yet: nothing to report.")
    else:
        episodes = episode_table(rows)
        experiment = manifest["experiment"]
        planner, learned = experiment.get("planner"), experiment.get("learned")
        for k, env in enumerate(manifest["envs"]):
            env_id, config_hash = env["id"], env["config_hash"]
            lines += ["", f"## {env_id}" + (f" {env['overrides']}" if env["overrides"] else "")]
            table = method_table(rows, episodes, env_id, config_hash, _method_order(manifest))
            lines += _method_section(table)
            if planner and learned:
                pairs = paired_episodes(episodes, env_id, config_hash, planner, learned)
                moving = _has_moving_obstacles(env["config"])
                if moving:
                    lines += _dynamic_section(bypass_tables(pairs), planner, learned)
                else:
                    lines += _static_section(situation_tables(pairs), planner, learned)
                figures += _figures(out, k, env_id, pairs, planner, learned, moving)
        tables: dict[str, dict[str, dict[str, Any]]] = {}
        # One row per id and method: from the plain id's entry, or from entries whose
        # overrides change what the methods see but not the episodes (the guidance channels a
        # checkpoint reads); where several entries play a method, the plain one counts.
        for env in sorted(manifest["envs"], key=lambda e: bool(e["overrides"])):
            if set(env["overrides"]) - OBSERVATION_ONLY:
                continue
            table = method_table(
                rows, episodes, env["id"], env["config_hash"], _method_order(manifest)
            )
            merged = tables.setdefault(env["id"], {})
            for method, entry in table.items():
                merged.setdefault(method, entry)
        summary = write_summary(out, tables)
        families = scaling_groups(list(tables))
        if families:
            lines += ["", "## Scaling against robot count", ""]
            lines += family_tables(summary, families)
            lifelong = {f: ids for f, ids in families.items() if is_lifelong(tables[ids[0][1]])}
            one_shot = {f: ids for f, ids in families.items() if f not in lifelong}
            if one_shot:
                figures += [_scaling_figure(out, summary, one_shot)]
            if lifelong:
                # The congestion curve: where adding robots stops adding throughput.
                figures += [_scaling_figure(out, summary, lifelong, LIFELONG_PANELS, "throughput")]
        one_shot_envs = [t for t in tables.values() if not is_lifelong(t)]
        # One bar group per env: unreadable beyond 12; lifelong robots are never home.
        if one_shot_envs and len(manifest["envs"]) <= 12:
            figures += [_success_figure(out, manifest, rows, episodes)]
        lines += ["", "## Figures", ""]
        lines += [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in figures]
    path = out / "report.md"
    with atomic_output(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


#: Columns of ``summary.parquet``: one row per (env, method).
SUMMARY_FIELDS = (
    ("success", "success"),
    ("robots_home", "reached"),
    ("path_ratio", "path_ratio"),
    ("makespan", "makespan"),
    ("sum_of_costs", "sum_of_costs"),
    ("soc_over_lb", "soc_over_lb"),
    ("soc_over_optimal", "soc_over_optimal"),
    ("collisions_robot", "collisions_robot"),
    ("plan_found", "plan_found"),
    ("solver_ms", "solver_ms"),
    ("throughput", "throughput"),
    ("goals_per_robot", "goals_per_robot"),
    ("service_time", "service_time"),
    ("service_over_lb", "service_over_lb"),
)


def write_summary(out: Path, tables: dict[str, dict[str, dict[str, Any]]]) -> pa.Table:
    """``out/summary.parquet``: one row per (env id, method) with each metric's mean and 95%
    half-width (``<metric>`` and ``<metric>_half``), the robot collisions' median, 95th
    percentile and max (``collisions_robot_median``, ``_p95``, ``_max``) and the episode
    count."""
    rows = []
    for env_id, table in tables.items():
        for method, t in table.items():
            row: dict[str, Any] = {"env_id": env_id, "method": method, "episodes": t["episodes"]}
            for name, key in SUMMARY_FIELDS:
                row[name] = t[key].mean
                row[f"{name}_half"] = t[key].half
            tail = t["collisions_robot_tail"]
            row |= {
                "collisions_robot_median": tail.median,
                "collisions_robot_p95": tail.p95,
                "collisions_robot_max": tail.max,
            }
            row["decision_ms_per_step"] = t["decision_ms_per_step"]
            rows.append(row)
    summary = pa.Table.from_pylist(rows)
    with atomic_output(out / "summary.parquet") as tmp:
        pq.write_table(summary, tmp)
    return summary


_COUNT = re.compile(r"-(\d+)r-v\d+$")


def scaling_groups(env_ids: list[str]) -> dict[str, list[tuple[int, str]]]:
    """Ids that differ only in their robot count (``...-{N}r-vK``), by family: ``{family:
    [(N, id), ...]}`` for the families with at least two counts, counts ascending."""
    groups: dict[str, list[tuple[int, str]]] = {}
    for env_id in env_ids:
        match = _COUNT.search(env_id)
        if match:
            family = env_id[: match.start()].removeprefix("mrpp/")
            groups.setdefault(family, []).append((int(match.group(1)), env_id))
    return {f: sorted(ids) for f, ids in groups.items() if len(ids) >= 2}


def family_tables(summary: pa.Table, families: dict[str, list[tuple[int, str]]]) -> list[str]:
    """A markdown table per family: success (CSR) and SoC / LB per method and robot count
    (lifelong families: throughput and service time over its lower bound); "-" where a method
    was not played."""
    data = summary.to_pylist()
    lines: list[str] = []
    for family, ids in families.items():
        # Every method played on any of the family's ids (a checkpoint only on its own one).
        family_ids = [env_id for _, env_id in ids]
        methods = list(dict.fromkeys(r["method"] for r in data if r["env_id"] in family_ids))
        lifelong = any(
            r.get("throughput") == r.get("throughput") and r.get("throughput") is not None
            for r in data
            if r["env_id"] == ids[0][1]
        )
        header = ["method", *[f"{n} robots" for n, _ in ids]]
        body = []
        for method in methods:
            cells = []
            for _, env_id in ids:
                row = next(
                    (r for r in data if r["env_id"] == env_id and r["method"] == method), None
                )
                if row is None:
                    cells.append("-")
                elif lifelong:
                    tp, ratio = row["throughput"], row["service_over_lb"]
                    cells.append(f"{tp:.2f} / {ratio:.2f}" if tp == tp else "-")
                else:
                    soc = row["soc_over_lb"]
                    cells.append(f"{100 * row['success']:.0f}% / {soc:.2f}" if soc == soc else "-")
            body.append([f"`{method}`", *cells])
        what = "throughput / service time over LB" if lifelong else "success / SoC over LB"
        lines += [f"**{family}** ({what})", "", *_md_table(header, body), ""]
    return lines


#: The two rows of panels of a scaling figure: (summary column, scale, axis label).
SCALING_PANELS = (("success", 100.0, "success (CSR, %)"), ("soc_over_lb", 1.0, "SoC / lower bound"))
LIFELONG_PANELS = (
    ("throughput", 1.0, "throughput (goals / step)"),
    ("service_over_lb", 1.0, "service time / lower bound"),
)


def method_styles(methods: list[str]) -> dict[str, dict[str, str]]:
    """A line style per method, none shared: matplotlib's ten colours, then the same colours
    dashed with square markers, then dotted with triangles, and so on."""
    dashes, markers = ("-", "--", ":", "-."), ("o", "s", "^", "D")
    return {
        m: {
            "color": f"C{k % 10}",
            "linestyle": dashes[(k // 10) % len(dashes)],
            "marker": markers[(k // 10) % len(markers)],
        }
        for k, m in enumerate(methods)
    }


def _scaling_figure(
    out: Path,
    summary: pa.Table,
    families: dict[str, list[tuple[int, str]]],
    panels: tuple[tuple[str, float, str], ...] = SCALING_PANELS,
    name: str = "scaling",
) -> Path:
    """Two metrics (``panels``) against robot count, a panel per family, a line per method:
    ``figures/{name}.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mrpp_bench.recording.figures import save_figure

    data = summary.to_pylist()
    methods = list(dict.fromkeys(r["method"] for r in data))
    styles = method_styles(methods)
    cols = min(4, len(families))
    blocks = math.ceil(len(families) / cols)
    fig, axes = plt.subplots(2 * blocks, cols, figsize=(3.3 * cols, 4.4 * blocks), squeeze=False)
    for j, (family, ids) in enumerate(families.items()):
        top, bottom = axes[2 * (j // cols), j % cols], axes[2 * (j // cols) + 1, j % cols]
        for method in methods:
            points = [
                (n, r)
                for n, env_id in ids
                for r in data
                if r["env_id"] == env_id and r["method"] == method
            ]
            if not points:
                continue
            counts = [n for n, _ in points]
            for ax, (key, scale, _) in zip((top, bottom), panels, strict=True):
                ax.errorbar(
                    counts,
                    [scale * r[key] for _, r in points],
                    yerr=[scale * (r[f"{key}_half"] or 0.0) for _, r in points],
                    markersize=3,
                    capsize=2,
                    label=method,
                    **styles[method],
                )
        top.set_title(family, fontsize=9)
        if panels[0][0] == "success":
            top.set_ylim(-5, 105)
        top.set_xticks([n for n, _ in ids])
        bottom.set_xticks([n for n, _ in ids])
        bottom.set_xlabel("robots", fontsize=8)
        if j % cols == 0:
            top.set_ylabel(panels[0][2], fontsize=8)
            bottom.set_ylabel(panels[1][2], fontsize=8)
    for j in range(len(families), blocks * cols):
        axes[2 * (j // cols), j % cols].axis("off")
        axes[2 * (j // cols) + 1, j % cols].axis("off")
    handles, labels = [], []
    for ax in axes.ravel():
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    path = out / "figures" / f"{name}.png"
    save_figure(fig, path, None)
    return path


def _has_moving_obstacles(config: dict[str, Any]) -> bool:
    num_moving = config.get("num_moving", 0)
    high = num_moving[1] if isinstance(num_moving, list | tuple) else num_moving
    return bool(high)


def _method_order(manifest: dict[str, Any]) -> list[str]:
    # The file's order (the manifest's JSON sorts its keys).
    return [label for label, _ in manifest["experiment"]["methods"]]


def _header(manifest: dict[str, Any], out: Path) -> list[str]:
    done = len(manifest["chunks"])
    total = manifest["chunks_total"]
    rows_done = sum(c["rows"] for c in manifest["chunks"].values())
    episodes_done = sum(c["episodes"] for c in manifest["chunks"].values())
    experiment = manifest["experiment"]
    status = "complete" if done == total else f"PARTIAL: {done} of {total} chunks"
    return [
        f"# Report: {experiment['name']} ({manifest['size']})",
        "",
        experiment.get("description", ""),
        "",
        f"- Results: `{out}` ({status}; {episodes_done} of {manifest['episodes_total']} "
        f"episodes ({100 * episodes_done / max(manifest['episodes_total'], 1):.1f}%), "
        f"{rows_done} robot rows)",
        f"- Protocol: {manifest['maps']} maps x {manifest['runs']} runs per env and method "
        f"(map seeds {experiment['base_seed']}..{experiment['base_seed'] + manifest['maps'] - 1}; "
        "run r of map m is `reset(seed=r, options={'map_seed': m})`)",
        "- Methods: "
        + ", ".join(
            f"`{label}` = `{manifest['methods'][label]['spec']}`"
            for label in _method_order(manifest)
        ),
        f"- mrpp-bench {manifest['version']}, git commit {manifest['git_commit']}"
        + (" (with local changes)" if manifest.get("git_dirty") else ""),
        "- Intervals (95%, `mrpp_bench.experiments.stats`): rates with the Wilson score "
        "interval, means ± 1.96 standard errors; robot-level ones (robots home, path ratio) "
        "clustered by episode, as the robots of an episode share its map and traffic (the "
        "runs of a map are taken as independent). Path ratio and mean path are over robots "
        "that reached their goal. Collisions per episode are heavy-tailed: their table gives "
        "the median, 95th percentile (linear between ranks) and max beside the mean.",
    ]


def _lifelong_section(table: dict[str, dict[str, Any]]) -> list[str]:
    header = [
        "method",
        "episodes",
        "throughput (goals / step)",
        "goals per robot",
        "service time (goals reached)",
        "its lower bound",
        "service / LB",
        "service time, every goal (open ones at their age)",
        "every goal / LB",
        "open goals' age",
        "robots with no goal",
        "lowest 32-step throughput",
        "wall / obstacle / robot collisions per episode",
        "decision ms per robot-step",
    ]
    rows = [
        [
            f"`{method}`",
            str(t["episodes"]),
            t["throughput"].text(3),
            t["goals_per_robot"].text(2),
            t["service_time"].text(2),
            t["service_lb"].text(2),
            t["service_over_lb"].text(3),
            t["service_time_all"].text(2),
            t["service_all_over_lb"].text(3),
            t["open_age"].text(1),
            t["robots_no_goal"].text(2),
            t["throughput_min_window"].text(3),
            " / ".join(t[f"collisions_{k}"].text(2) for k in ("wall", "obstacle", "robot")),
            f"{t['decision_ms_per_step']:.3f}",
        ]
        for method, t in table.items()
    ]
    intro = (
        "Lifelong (docs/rules.md#lifelong): goals reached per step (read this first); service "
        "time from a goal's issue to its arrival over the goals reached, beside the BFS "
        "distance at issue (it leaves out the goals still open, so a method that strands "
        "robots looks faster there: read the service time over every goal, open ones at their "
        "age, with the open goals' age and the robots that reached none); the lowest "
        "throughput of any 32-step window (0: a jam):"
    )
    return ["", intro, "", *_md_table(header, rows), *_collision_section(table)]


def _collision_section(table: dict[str, dict[str, Any]]) -> list[str]:
    """Collisions per episode by kind: the mean beside the median, 95th percentile and max."""
    header = ["method"]
    for kind in COLLISION_KINDS:
        header += [f"{kind}: mean", f"{kind}: median / p95 / max"]
    rows = []
    for method, t in table.items():
        row = [f"`{method}`"]
        for kind in COLLISION_KINDS:
            row += [t[f"collisions_{kind}"].text(2), t[f"collisions_{kind}_tail"].text()]
        rows.append(row)
    intro = (
        "Collisions per episode (heavy-tailed: most episodes have none and a few have many, so "
        "the mean is given beside the median, the 95th percentile and the max):"
    )
    return ["", intro, "", *_md_table(header, rows)]


def _method_section(table: dict[str, dict[str, Any]]) -> list[str]:
    if is_lifelong(table):
        return _lifelong_section(table)
    header = [
        "method",
        "episodes",
        "success (CSR)",
        "robots home (ISR)",
        "path ratio",
        "makespan",
        "SoC / LB",
        "SoC / optimum",
        "search range",
        "wall / obstacle / robot collisions per episode",
        "plan found",
        "solver ms per instance",
        "decision ms per robot-step",
    ]
    rows = []
    for method, t in table.items():
        rows.append(
            [
                f"`{method}`",
                str(t["episodes"]),
                t["success"].percent(),
                t["reached"].percent(),
                t["path_ratio"].text(3),
                t["makespan"].text(1),
                t["soc_over_lb"].text(3),
                t["soc_over_optimal"].text(3),
                t["search_range"].text(1),
                " / ".join(t[f"collisions_{k}"].text(2) for k in ("wall", "obstacle", "robot")),
                t["plan_found"].percent(),
                t["solver_ms"].text(0),
                f"{t['decision_ms_per_step']:.3f}",
            ]
        )
    intro = "Every method (success and collisions: numbers the study did not report):"
    return ["", intro, "", *_md_table(header, rows), *_collision_section(table)]


def _static_section(tables: dict[int, dict[str, Any]], planner: str, learned: str) -> list[str]:
    lines = [
        "",
        f"Situations of the paired episodes (`{learned}` against `{planner}`, "
        "docs/rules.md#metrics): "
        + "; ".join(f"{s}: {what}" for s, what in SITUATIONS.items())
        + ".",
        "",
        f"**Table 1: search range** (`{planner}` / `{learned}`)",
        "",
    ]
    lines += _md_table(
        ["situation", "episodes", planner, learned, "the study's (A* / learned)"],
        [
            [
                str(s),
                str(t["count"]),
                t["planner_range"].text(1),
                t["learned_range"].text(1),
                "{} / {}".format(*STUDY_TABLE1[s]),
            ]
            for s, t in tables.items()
        ],
    )
    lines += [
        "",
        f"**Table 2: mean robot path** in moves, waits excluded, over robots home "
        f"(`{planner}` / `{learned}`)",
        "",
    ]
    lines += _md_table(
        ["situation", planner, learned, "the study's (A* / learned)"],
        [
            [
                str(s),
                t["planner_path"].text(1),
                t["learned_path"].text(1),
                "{} / {}".format(*STUDY_TABLE2[s]),
            ]
            for s, t in tables.items()
        ],
    )
    study_total = sum(STUDY_TABLE3.values())
    lines += ["", "**Table 3: how often each situation occurred**", ""]
    lines += _md_table(
        ["situation", "episodes", "share", "the study's (of 5000)", "the study's share"],
        [
            [
                str(s),
                str(t["count"]),
                "-" if math.isnan(t["share"]) else f"{100 * t['share']:.1f}%",
                str(STUDY_TABLE3[s]),
                f"{100 * STUDY_TABLE3[s] / study_total:.1f}%",
            ]
            for s, t in tables.items()
        ],
    )
    return lines


def _dynamic_section(tables: dict[str, Any], planner: str, learned: str) -> list[str]:
    lines = [
        "",
        f"**Table 4: search range at bypasses** (`{planner}` / `{learned}`): paired episodes in "
        f"which `{planner}`'s robots changed course (its `bypasses`: a new path that differs "
        "from the rest of the old one, around a moving obstacle or, in a recovery, a robot; "
        "summed over the robots) once, and twice or more",
        "",
    ]
    names = {1: "first bypass (1)", 2: "second bypass (2+)"}
    lines += _md_table(
        ["bypasses", "episodes", planner, learned, "the study's (D* / learned)"],
        [
            [
                names[row],
                str(t["count"]),
                t["planner_range"].text(1),
                t["learned_range"].text(1),
                "{} / {}".format(*STUDY_TABLE4[row]),
            ]
            for row, t in tables["table4"].items()
        ],
    )
    t5 = tables["table5"]
    lines += ["", "**Table 5: search range** over every paired episode", ""]
    lines += _md_table(
        ["", planner, learned, "the study's (D* / learned)"],
        [
            ["min", f"{t5['planner']['min']:.0f}", f"{t5['learned']['min']:.0f}", "66 / 66"],
            ["max", f"{t5['planner']['max']:.0f}", f"{t5['learned']['max']:.0f}", "294 / 237"],
            ["mean", t5["planner"]["mean"].text(1), t5["learned"]["mean"].text(1), "188 / 141"],
        ],
    )
    return lines


def _figures(
    out: Path,
    k: int,
    env_id: str,
    pairs: dict[str, np.ndarray],
    planner: str,
    learned: str,
    moving: bool,
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mrpp_bench.recording.figures import save_figure

    slug = f"e{k:02d}-{env_id.replace('/', '_')}"
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ranges = [pairs[f"{side}_search_range"] for side in ("planner", "learned")]
    both = np.concatenate(ranges)
    bins = np.histogram_bin_edges(both, bins=40) if len(both) else 40  # one set of bins
    for values, method in zip(ranges, (planner, learned), strict=True):
        axes[0].hist(values, bins=bins, alpha=0.6, label=method)

    axes[0].set_xlabel("search range (cells)")
    axes[0].set_ylabel("episodes")
    axes[0].legend()
    if moving:
        groups = [
            ("1 bypass", pairs["planner_episode_bypasses"] == 1),
            ("2+", pairs["planner_episode_bypasses"] >= 2),
        ]
    else:
        groups = [(f"situation {s}", pairs["situation"] == s) for s in SITUATIONS]
    x = np.arange(len(groups))
    for j, (side, method) in enumerate((("planner", planner), ("learned", learned))):
        est = [Estimate.of(pairs[f"{side}_search_range"][mask]) for _, mask in groups]
        axes[1].bar(
            x + (j - 0.5) * 0.38,
            [e.mean for e in est],
            0.38,
            yerr=[0 if math.isnan(e.half) else e.half for e in est],
            label=method,
        )
    axes[1].set_xticks(x, [name for name, _ in groups])
    axes[1].set_ylabel("mean search range (95% interval)")
    axes[1].legend()
    path = out / "figures" / f"{slug}-search-range.png"
    save_figure(fig, path, env_id)
    return [path]


def _success_figure(out: Path, manifest: dict[str, Any], rows: pa.Table, episodes) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mrpp_bench.recording.figures import save_figure

    envs = manifest["envs"]
    methods = _method_order(manifest)
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(envs) * len(methods) / 2), 3.6))
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        means, halves = [], []
        for env in envs:
            table = method_table(rows, episodes, env["id"], env["config_hash"]).get(method)
            e = table["reached"] if table else Estimate(math.nan, math.nan, 0)
            means.append(100 * e.mean)
            halves.append(0 if math.isnan(e.half) else 100 * e.half)
        ax.bar(
            np.arange(len(envs)) + (j - (len(methods) - 1) / 2) * width,
            means,
            width,
            yerr=halves,
            label=method,
        )
    ax.set_xticks(np.arange(len(envs)), [e["id"].removeprefix("mrpp/") for e in envs], fontsize=8)
    ax.set_ylabel("robots home (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    path = out / "figures" / "robots-home.png"
    save_figure(fig, path, None)
    return path
