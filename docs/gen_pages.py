"""Pages the site generates while it builds (mkdocs-gen-files), so they cannot drift from the code:

- ``env/{family}.md``: one page per env family, from the presets (``FAMILY_PAGES``,
  ``family_of``), the env's docstring sections, a picture and an animation of an episode played
  at build time, and the family's committed reference results;
- ``results/*.md``, ``checkpoints.md``, ``benchmarks.md``: the committed results' READMEs, their
  figures and links moved to where the site has them.
"""

from __future__ import annotations

import functools
import inspect
import math
import os
import re
import tempfile
from collections import defaultdict
from pathlib import Path

import griffe
import matplotlib.pyplot as plt
import mkdocs_gen_files
import numpy as np
import pyarrow.parquet as pq

import mrpp_bench
from mrpp_bench.core import rewards
from mrpp_bench.core.config import EnvConfig
from mrpp_bench.core.maps import save_movingai_map, warehouse_map
from mrpp_bench.core.observation import CHANNELS, GUIDANCE_CHANNELS
from mrpp_bench.core.world import ACTION_NAMES
from mrpp_bench.envs.mrpp_env import MultiRobotGridEnv
from mrpp_bench.envs.presets import ALL_PRESETS, FAMILY_PAGES, family_of
from mrpp_bench.experiments.runner import run_methods
from mrpp_bench.recording.animation import write_animation

ROOT = Path(__file__).resolve().parent.parent
#: Frames an env page's animation keeps at most (a long episode is drawn every k-th step).
MAX_FRAMES = 60
#: Committed results shown on the env pages: (summary file, columns as (field, header)).
RESULTS = {
    "reference": (
        ROOT / "experiments/results/reference/summary.parquet",
        [
            ("success", "success (CSR)"),
            ("robots_home", "robots home (ISR)"),
            ("soc_over_lb", "SoC / LB"),
            ("makespan", "makespan"),
            ("collisions_robot", "robot collisions"),
        ],
    ),
    "lifelong": (
        ROOT / "experiments/results/lifelong/summary.parquet",
        [
            ("throughput", "throughput (goals / step)"),
            ("goals_per_robot", "goals / robot"),
            ("service_over_lb", "service time / bound"),
            ("collisions_robot", "robot collisions"),
        ],
    ),
}
#: Repository files the site holds as its own pages (links to them are moved there).
COPIED_PAGES = {
    "experiments/results/reference/README.md": "results/reference.md",
    "experiments/results/lifelong/README.md": "results/lifelong.md",
    "experiments/results/paper_static_full/README.md": "results/paper-static-full.md",
    "experiments/results/paper_static_paper/report.md": "results/study-static.md",
    "experiments/results/training_archive/README.md": "results/training-archive.md",
    "experiments/results/general_demo_paper/README.md": "results/general-demo.md",
    "checkpoints/README.md": "checkpoints.md",
    "benchmarks/RESULTS.md": "benchmarks.md",
    "experiments/results/reference_classical/README.md": "results/reference-classical.md",
    "CHANGELOG.md": "changelog.md",
}
COPIED_FIGURES = {
    "experiments/results/reference/figures/scaling.png": "results/reference/scaling.png",
    "experiments/results/reference_classical/figures/scaling.png": (
        "results/reference-classical/scaling.png"
    ),
    "experiments/results/lifelong/figures/throughput.png": "results/lifelong/throughput.png",
    "experiments/results/general_demo_paper/figures/scaling.png": (
        "results/general-demo/scaling.png"
    ),
    "experiments/results/paper_static_paper/figures/e00-mrpp_PaperStatic-v0-search-range.png": (
        "results/study-static/search-range.png"
    ),
    "experiments/results/paper_static_paper/figures/robots-home.png": (
        "results/study-static/robots-home.png"
    ),
}


#: Copied result pages that show their results, not prose alone: each gets its report's
#: per-family scaling tables and its figures (those of ``COPIED_FIGURES`` in its folder).
RESULT_PAGES = {
    "experiments/results/reference/README.md": "experiments/results/reference/report.md",
    "experiments/results/reference_classical/README.md": (
        "experiments/results/reference_classical/report.md"
    ),
    "experiments/results/lifelong/README.md": "experiments/results/lifelong/report.md",
}
#: The report's section the pages show, up to the next one.
SCALING_SECTION = "## Scaling against robot count"


def results_section(source: str) -> str:
    """The figures and the per-family scaling tables of a copied result page's report."""
    report = RESULT_PAGES[source]
    text = (ROOT / report).read_text()
    if SCALING_SECTION not in text:
        raise SystemExit(f"{report} has no {SCALING_SECTION!r} section: the site shows it")
    tables = text.split(SCALING_SECTION, 1)[1].split("\n## ", 1)[0].strip()
    page = Path(COPIED_PAGES[source]).parent
    folder = Path(source).parent.as_posix() + "/figures/"
    figures = [
        f"![{Path(repo).stem}]({os.path.relpath(site, page)})"
        for repo, site in COPIED_FIGURES.items()
        if repo.startswith(folder)
    ]
    return "\n\n".join(
        [
            "## The results",
            f"From `{report}` in the repository: its per-family tables against robot count "
            "(the whole report has every id's table, collisions included; each env page shows "
            "its family's rows of the summary).",
            *figures,
            tables,
        ]
    )


def markdown(text: str) -> str:
    """reStructuredText spans of the docstrings (````x````) as Markdown code spans."""
    return re.sub(r"``(.+?)``", r"`\1`", text, flags=re.S)


@functools.cache
def docstring_sections(obj: object) -> dict[str, str]:
    """The titled sections of a Google-style docstring (``Observation:``, ...), by title."""
    parsed = griffe.Docstring(inspect.cleandoc(obj.__doc__), parser="google").parse(
        warn_missing_types=False
    )
    sections = {}
    for section in parsed:
        if section.kind.value == "admonition":
            sections[section.title] = markdown(section.value.contents)
        elif section.kind.value == "parameters":
            sections["Arguments"] = "\n".join(
                f"- `{p.name}`: {markdown(p.description)}" for p in section.value
            )
    return sections


def _value(value: object) -> str:
    return "-" if value is None else f"`{value!r}`" if isinstance(value, str) else f"`{value}`"


def ids_table(presets) -> str:
    """A row per registered id: its map, robots, obstacles and rules, and its spaces."""
    head = (
        "| id | map | robots | moving obstacles | on_goal | steps | actions | view | reward "
        "| observation |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = []
    for preset in presets:
        c = preset.config
        if preset.requires:  # MovingAI-v0: no map without a file
            shape = "(5, 11, 11)"
        else:
            env = mrpp_bench.make(preset.env_id)
            shape = str(env.observation_space(env.possible_agents[0]).shape)
        moving = f"{c.num_moving} ({c.moving_model})" if c.num_moving else "none"
        kind = dict(preset.fixed).get("map_kind", c.map_kind)
        size = "from the file" if kind == "movingai" else f"{c.height}x{c.width}"
        rows.append(
            f"| `{preset.env_id}` | {kind} {size} | {c.num_robots} | {moving} | "
            f"`{c.on_goal}` | {c.max_steps} | {c.action_set} | {c.view} | {c.reward} | {shape} |"
        )
    return "\n".join([head, *rows])


def rules_tables(presets) -> dict[str, str]:
    """Action, observation-channel and reward tables for the rules the family's ids use (from
    the constants the code itself reads)."""
    action_sets = sorted({p.config.action_set for p in presets})
    actions = "| action | " + " | ".join(action_sets) + " |\n|---|" + "---|" * len(action_sets)
    for k in range(5):
        actions += f"\n| {k} | " + " | ".join(ACTION_NAMES[a][k] for a in action_sets) + " |"
    relative = "relative" in action_sets
    channels = (
        "| channel | shows |\n|---|---|\n"
        + "\n".join(
            f"| {k} | {name.replace('_', ' ')}"
            + (" (relative actions only)" if name == "ahead" else "")
            + " |"
            for k, name in enumerate(CHANNELS)
            if name != "ahead" or relative
        )
        + (
            '\n| +4 | with `guidance="cost_to_go"` (an option): '
            + ", ".join(name.replace("_", " ") for name in GUIDANCE_CHANNELS)
            + " (a step that way brings the robot closer to its goal) |"
        )
    )
    rows = []
    kinds = sorted({p.config.reward for p in presets})
    if "sparse" in kinds:
        rows.append(f"| `sparse` | arrival | {rewards.SPARSE_GOAL:+g} |")
    if {"paper", "paper_astar"} & set(kinds):
        names = " / ".join(f"`{k}`" for k in kinds if k.startswith("paper"))
        p = rewards.PAPER_ACTION_TERM
        rows += [
            f"| {names} | closer to the goal (Euclidean) / not | "
            f"{rewards.PAPER_PROGRESS:+g} / {-rewards.PAPER_PROGRESS:+g} |",
            f"| {names} | forward / turn / back or wait (read against the heading) | "
            f"{p[0]:+g} / {p[1]:+g} / {p[3]:+g} |",
            f"| {names} | a collision (instead of arrival) | {rewards.PAPER_COLLISION:+g} |",
        ]
        if "paper" in kinds:
            rows.append(f"| `paper` | arrival | {rewards.PAPER_GOAL:+g} |")
        if "paper_astar" in kinds:
            rows.append(
                f"| `paper_astar` | arrival after T steps, L* the A* length | "
                f"{rewards.PAPER_GOAL:g} * min(1, L*/T) |"
            )
    reward = "| reward | when | value |\n|---|---|---|\n" + "\n".join(rows)
    return {"Action": actions, "Observation": channels, "Reward": reward}


def config_table(presets) -> str:
    """Every config field the family's ids set away from ``EnvConfig()``'s default."""
    default = EnvConfig()
    rows = []
    for field in EnvConfig.__dataclass_fields__:
        values = {getattr(p.config, field) for p in presets}
        if values != {getattr(default, field)}:
            shown = ", ".join(sorted(_value(v) for v in values))
            rows.append(f"| `{field}` | {shown} | {_value(getattr(default, field))} |")
    if not rows:
        return ""
    return "| field | this family | `EnvConfig()` default |\n|---|---|---|\n" + "\n".join(rows)


def results_tables(ids: list[str]) -> str:
    """The family's rows of the committed reference and lifelong summaries."""
    parts = []
    for name, (path, columns) in RESULTS.items():
        if not path.is_file():
            raise SystemExit(
                f"{path.relative_to(ROOT)} is missing: it is committed with the results; "
                "restore it (git checkout) or remake it with the command in its README"
            )
        table = pq.read_table(path).to_pylist()
        rows = [r for r in table if r["env_id"] in ids]
        if not rows:
            continue
        head = "| id | method | " + " | ".join(h for _, h in columns) + " |"
        lines = [head, "|---|---|" + "---|" * len(columns)]
        for r in sorted(rows, key=lambda r: (ids.index(r["env_id"]), r["method"])):
            cells = []
            for field, _ in columns:
                value = r.get(field)
                if value is None or (isinstance(value, float) and math.isnan(value)):
                    cells.append("-")
                else:
                    half = r.get(f"{field}_half")
                    ok = half is not None and not math.isnan(half) and half > 0
                    cells.append(f"{value:.3g} ± {half:.2g}" if ok else f"{value:.3g}")
            short = r["env_id"].removeprefix("mrpp/")
            lines.append(f"| `{short}` | {r['method']} | " + " | ".join(cells) + " |")
        parts.append(
            f"From `experiments/results/{name}/` ([how it was made](../results/{name}.md); "
            f"{rows[0]['episodes']} instances per id, 95% intervals):\n\n" + "\n".join(lines)
        )
    return "\n\n".join(parts)


def _movingai_files(folder: Path) -> dict[str, object]:
    """A small MovingAI map written for the page's episode (the id needs a file)."""
    path = folder / "warehouse.map"
    rng = np.random.default_rng(0)
    save_movingai_map(
        warehouse_map(rng, 24, 32, shelf_length=6, shelf_depth=2, aisle_width=1, band_width=4),
        path,
    )
    return {"map_path": str(path), "num_robots": 8}


def media(slug: str, presets, folder: Path) -> tuple[str, str]:
    """Write the family's picture (reset frame) and animation; return their site paths."""
    # The smallest id, with moving obstacles where the family has them (they show the rules).
    moving = [p for p in presets if p.config.num_moving and p.config.on_goal != "stay"]
    pick = min(moving or presets, key=lambda p: p.config.num_robots)
    overrides = _movingai_files(folder) if "map_path" in pick.requires else {}
    methods = ["astar", "pibt"] if pick.config.goal_mode == "random" else ["astar", "dstar_lite"]
    obstacles, results = run_methods(pick.env_id, 0, methods, overrides)
    env = mrpp_bench.make(pick.env_id, render_mode="rgb_array", **overrides)
    env.reset(seed=0)
    picture, animation = f"env/img/{slug}.png", f"env/img/{slug}.gif"
    png, gif = folder / f"{slug}.png", folder / f"{slug}.gif"
    plt.imsave(png, env.render())
    last = max(r.trace.length for r in results.values())
    write_animation(
        gif,
        f"{pick.env_id}  seed 0",
        obstacles,
        {m: r.trace for m, r in results.items()},
        env.config.on_goal,
        fps=6,
        every=max(1, math.ceil(last / MAX_FRAMES)),
    )
    for source, target in ((png, picture), (gif, animation)):
        with mkdocs_gen_files.open(target, "wb") as f:
            f.write(source.read_bytes())
    caption = f"`{pick.env_id}`, seed 0: " + " and ".join(f"`{m}`" for m in methods)
    return picture, animation, caption


def env_page(slug: str, presets, folder: Path) -> str:
    title, what = FAMILY_PAGES[slug]
    sections = docstring_sections(MultiRobotGridEnv)
    tables = rules_tables(presets)
    picture, animation, caption = media(slug, presets, folder)
    first = presets[0]
    env = None if first.requires else mrpp_bench.make(first.env_id)
    spaces = (
        f"| Action space | `{env.action_space(env.possible_agents[0])}` |\n"
        f"| Observation space | `{env.observation_space(env.possible_agents[0])}` |\n"
        if env
        else "| Action space | `Discrete(5)` |\n"
    )
    make_line = (
        f'mrpp_bench.make("{first.env_id}", map_path="room.map")'
        if first.requires
        else f'mrpp_bench.make("{first.env_id}")'
    )
    ids = [p.env_id for p in presets]
    results = results_tables(ids)
    parts = [
        f"# {title}",
        what,
        f"![the map at reset](img/{Path(picture).name}){{ width=260 }} "
        f"![an episode](img/{Path(animation).name})\n\n*{caption} (left: the map at reset; "
        "robots are filled squares, goals outlined squares in the robot's colour, moving "
        "obstacles black discs).*",
        f"| | |\n|---|---|\n{spaces}| Import | `{make_line}` |\n"
        f"| Agents | `robot_0 .. robot_{{n-1}}` |",
        "## Registered ids",
        ids_table(presets),
        config_table(presets),
        *(
            f"## {name}\n\n{tables[name]}\n\n{sections[name]}"
            for name in ("Observation", "Action", "Reward")
        ),
        f"## Episode end\n\n{sections['Episode end']}",
        f"## Arguments\n\n{sections['Arguments']}\n\nEvery field of "
        "[`EnvConfig`](../api.md#mrpp_bench.core.config.EnvConfig) can be overridden: "
        f'`mrpp_bench.make("{first.env_id}", max_steps=128)`.',
        "## Reference results\n\n"
        + (results or "No committed reference results for this family yet."),
        f"## Rendering\n\n{sections['Rendering']}",
        f"## Version history\n\n{sections['Version history']}\n\nWhat changed in each release "
        "of the package: the [changelog](../changelog.md).",
    ]
    return "\n\n".join(part for part in parts if part) + "\n"


def relink(text: str, source: str) -> str:
    """Move a copied page's relative links to the site's pages, or name the repository file."""
    here = Path(COPIED_PAGES[source]).parent

    def move(match: re.Match) -> str:
        label, target = match.group(1), match.group(2)
        if re.match(r"[a-z]+:|#", target):
            return match.group(0)
        path, _, anchor = target.partition("#")
        repo = os.path.normpath(Path(source).parent / path)
        site = COPIED_PAGES.get(repo) or COPIED_FIGURES.get(repo)
        if site is None:
            return f"{label.lstrip('!')[1:-1]} (`{repo}` in the repository)"
        return f"{label}({os.path.relpath(site, here)}{'#' + anchor if anchor else ''})"

    return re.sub(r"(!?\[[^\]]*\])\(([^)\s]+)\)", move, text)


def copy_results() -> None:
    for source, target in COPIED_FIGURES.items():
        with mkdocs_gen_files.open(target, "wb") as f:
            f.write((ROOT / source).read_bytes())
    for source, target in COPIED_PAGES.items():
        text = relink((ROOT / source).read_text(), source)
        if source in RESULT_PAGES:
            text = text.rstrip("\n") + "\n\n" + results_section(source) + "\n"
        with mkdocs_gen_files.open(target, "w") as f:
            f.write(text)
        mkdocs_gen_files.set_edit_path(target, source)


def main() -> None:
    families = defaultdict(list)
    for preset in ALL_PRESETS:
        families[family_of(preset.env_id)].append(preset)
    with tempfile.TemporaryDirectory() as tmp:
        for slug in FAMILY_PAGES:
            with mkdocs_gen_files.open(f"env/{slug}.md", "w") as f:
                f.write(env_page(slug, families[slug], Path(tmp)))
    copy_results()


main()
