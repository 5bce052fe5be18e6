"""Experiment files: which envs, which methods, how many maps and runs, read from TOML.

An experiment file (``experiments/*.toml``) names envs (with config overrides), methods (a label
each), the number of generated maps and runs per map for each size (``quick``, ``paper``,
``full``), the base seed, the output folder, the episodes to record, and which methods the
report pairs for the study's tables. ``load_experiment`` reads and checks one; every mistake
raises ``ExperimentError`` naming the file, the field and its line, before any work starts.

Example::

    name = "paper_static"
    base_seed = 0                 # map m of a sweep has map seed base_seed + m
    output_dir = "runs/paper_static"
    record_episodes = 1           # the first (map, run) episodes recorded, methods side by side
    chunk_episodes = 200          # episodes per result file

    [[envs]]
    id = "mrpp/PaperStatic-v0"
    overrides = {}                # EnvConfig fields, as `--set` takes them

    [methods]                     # label = method (a planner, dqn:PATH, package.module:Class)
    astar = "astar"
    dqn = "dqn:checkpoints/paper_static_shared.pt"

    [report]                      # optional: the study's paired tables
    planner = "astar"
    learned = "dqn"

    [sizes.quick]
    maps = 10
    runs = 2
"""

from __future__ import annotations

import difflib
import hashlib
import json
import re
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

SIZES = ("quick", "paper", "full")
_TOP_FIELDS = {
    "name": "the experiment's name (a string)",
    "description": "what it measures (a string)",
    "base_seed": "the map seed of map 0 (an integer >= 0)",
    "output_dir": "the default --out folder (a string)",
    "record_episodes": "episodes to record (an integer >= 0)",
    "chunk_episodes": "episodes per result file (an integer >= 1)",
    "envs": "the envs ([[envs]] tables with id and overrides)",
    "methods": "the methods ([methods] label = method)",
    "report": "the methods the report pairs ([report] planner, learned)",
    "sizes": "maps and runs per size ([sizes.quick], [sizes.paper], [sizes.full])",
}
_ENV_FIELDS = {
    "id": "a registered env id",
    "overrides": "EnvConfig fields to change",
    "methods": "the method labels to run on this env (default: every method)",
}
_REPORT_FIELDS = {"planner": "a method label", "learned": "a method label"}
_SIZE_FIELDS = {"maps": "an integer >= 1", "runs": "an integer >= 1"}
_LABEL = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")


class ExperimentError(ValueError):
    """A bad experiment file: the message names the file, the field, its line and the fix."""


@dataclass(frozen=True)
class EnvEntry:
    """One env of an experiment: a registered id, its config overrides, and optionally the
    method labels that run on it (None: every method of the file)."""

    id: str
    overrides: tuple[tuple[str, Any], ...] = ()
    methods: tuple[str, ...] | None = None

    @property
    def override_dict(self) -> dict[str, Any]:
        return dict(self.overrides)


@dataclass(frozen=True)
class Size:
    """How much of the protocol a size runs: ``maps`` generated maps, ``runs`` runs on each."""

    maps: int
    runs: int

    @property
    def episodes(self) -> int:
        return self.maps * self.runs


@dataclass(frozen=True)
class Experiment:
    """A checked experiment file (frozen: pass it around, never mutate it).

    Attributes:
        methods: ``(label, method spec)`` pairs, in file order.
        planner, learned: The labels the report pairs for the study's tables (or None).
        path: The file it was read from.
    """

    name: str
    description: str
    base_seed: int
    output_dir: str
    record_episodes: int
    chunk_episodes: int
    envs: tuple[EnvEntry, ...]
    methods: tuple[tuple[str, str], ...]
    sizes: tuple[tuple[str, Size], ...]
    planner: str | None = None
    learned: str | None = None
    path: str = ""

    def size(self, name: str) -> Size:
        """The size called ``name``.

        Raises:
            ExperimentError: if the file does not define it.
        """
        sizes = dict(self.sizes)
        if name not in sizes:
            raise ExperimentError(
                f"{self.path}: size {name!r} is not defined; this file has "
                f"{', '.join(sizes)} (add a [sizes.{name}] table with maps and runs)"
            )
        return sizes[name]

    def as_dict(self) -> dict[str, Any]:
        """Plain data (for the manifest), without the file path."""
        data = asdict(self)
        data.pop("path")
        return data

    def fingerprint(self) -> str:
        """A hash of what decides the rows (not the sizes, output folder or recordings)."""
        data = self.as_dict()
        for key in ("sizes", "output_dir", "record_episodes", "description"):
            data.pop(key)
        for env in data["envs"]:
            if env["methods"] is None:  # files from before per-env methods keep their hash
                del env["methods"]
        text = json.dumps(data, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _line_of(text: str, section: str | None, key: str, occurrence: int = 0) -> int | None:
    """The 1-based line of ``key = ...`` in ``[section]`` (or the top level), else None.

    ``occurrence`` picks among repeated ``[[section]]`` tables. Inline tables
    (``sizes = {quick = {...}}``) are found by the key's name anywhere, as a fallback.
    """
    current: str | None = None
    seen = -1
    key_line = re.compile(rf"^\s*(?:\"{re.escape(key)}\"|{re.escape(key)})\s*=")
    fallback = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?", line)
        if header:
            current = header.group(1)
            if current == section:
                seen += 1
            if section is not None and current == section and key == "" and seen == occurrence:
                return number
            continue
        if key_line.match(line):
            if current == section and (section is None or seen == occurrence):
                return number
            fallback = fallback or number
    return fallback


class _Reader:
    """Checks one file's fields, naming the file and line in every error."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.text = text

    def fail(self, where: str, message: str, section: str | None, key: str, k: int = 0):
        line = _line_of(self.text, section, key, k)
        at = f"{self.path}" + (f", line {line}" if line else "")
        raise ExperimentError(f"{at}: {where}: {message}")

    def check_keys(
        self,
        table: dict[str, Any],
        allowed: dict[str, str],
        where: str,
        section: str | None,
        k: int = 0,
    ) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                known = ", ".join(f"{name} ({what})" for name, what in allowed.items())
                self.fail(
                    f"{where}{key}",
                    f"unknown field; {hint}known fields: {known}",
                    section,
                    key,
                    k,
                )

    def integer(
        self, table: dict, key: str, low: int, default: int | None, section: str | None, k=0
    ):
        where = f"{section}." if section else ""
        if key not in table:
            if default is None:
                self.fail(
                    f"{where}{key}",
                    f"missing; give an integer >= {low}",
                    section,
                    "" if section else key,
                    k,
                )
            return default
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            self.fail(
                f"{where}{key}", f"must be an integer >= {low}, got {value!r}", section, key, k
            )
        return value

    def string(self, table: dict, key: str, default: str | None, section: str | None, k=0):
        where = f"{section}." if section else ""
        if key not in table:
            if default is None:
                self.fail(f"{where}{key}", "missing; give a string", section, key, k)
            return default
        value = table[key]
        if not isinstance(value, str) or not value.strip():
            self.fail(
                f"{where}{key}", f"must be a non-empty string, got {value!r}", section, key, k
            )
        return value


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def load_experiment(path: str | Path) -> Experiment:
    """Read and check an experiment file (the fields are in this module's docstring).

    Only the file's own shape is checked here; ``mrpp_bench.experiments.sweep.check_plan``
    also makes every env and loads every method before a sweep starts.

    Raises:
        ExperimentError: for a missing or unreadable file, bad TOML, an unknown field, a value
            of the wrong type or range, or a report label that is not a method.
    """
    path = Path(path)
    if not path.is_file():
        folder = path.parent if path.parent.is_dir() else Path("experiments")
        names = sorted(str(p) for p in folder.glob("*.toml")) if folder.is_dir() else []
        close = difflib.get_close_matches(str(path), names, n=1, cutoff=0.6)
        hint = f"did you mean {close[0]}? " if close else ""
        raise ExperimentError(
            f"no experiment file {path}; {hint}the shipped ones are in experiments/ "
            "(e.g. experiments/paper_static.toml)"
        )
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ExperimentError(f"{path}: not valid TOML: {err}") from err
    r = _Reader(path, text)
    r.check_keys(data, _TOP_FIELDS, "", None)

    envs_raw = data.get("envs")
    if not isinstance(envs_raw, list) or not envs_raw:
        r.fail("envs", 'missing or empty; add [[envs]] tables with id = "mrpp/..."', None, "envs")
    envs = []
    for k, entry in enumerate(envs_raw):
        if not isinstance(entry, dict):
            r.fail(f"envs[{k}]", "must be a table with id and overrides", None, "envs")
        r.check_keys(entry, _ENV_FIELDS, f"envs[{k}].", "envs", k)
        env_id = r.string(entry, "id", None, "envs", k)
        overrides = entry.get("overrides", {})
        if not isinstance(overrides, dict):
            r.fail(
                f"envs[{k}].overrides",
                "must be a table of EnvConfig fields",
                "envs",
                "overrides",
                k,
            )
        # TOML arrays are lists; configs take tuples (num_moving = [1, 4] means (1, 4)).
        frozen = {key: _tuples(value) for key, value in overrides.items()}
        chosen = entry.get("methods")
        if chosen is not None and (
            not isinstance(chosen, list)
            or not chosen
            or not all(isinstance(label, str) for label in chosen)
        ):
            r.fail(
                f"envs[{k}].methods",
                'must be a non-empty list of method labels, e.g. ["astar", "lacam"]',
                "envs",
                "methods",
                k,
            )
        envs.append(
            EnvEntry(
                env_id,
                tuple(sorted(frozen.items())),
                None if chosen is None else tuple(chosen),
            )
        )
    if len({(e.id, e.overrides) for e in envs}) != len(envs):
        r.fail("envs", "the same env and overrides are listed twice; drop one", None, "envs")

    methods_raw = data.get("methods")
    if not isinstance(methods_raw, dict) or not methods_raw:
        r.fail("methods", 'missing or empty; add [methods] with label = "method"', "methods", "")
    methods = []
    for label, spec in methods_raw.items():
        if not _LABEL.match(label):
            r.fail(
                f"methods.{label}",
                "a label is a letter then letters, digits, '_' or '-'",
                "methods",
                label,
            )
        if not isinstance(spec, str) or not spec.strip():
            r.fail(
                f"methods.{label}",
                f'must be a method string (e.g. "astar" or "dqn:PATH"), got {spec!r}',
                "methods",
                label,
            )
        methods.append((label, spec))

    labels = [label for label, _ in methods]
    for k, env in enumerate(envs):
        unknown = [label for label in env.methods or () if label not in labels]
        if unknown:
            close = difflib.get_close_matches(unknown[0], labels, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            r.fail(
                f"envs[{k}].methods",
                f"{unknown[0]!r} is not a method label of this file{hint}; the labels are "
                f"{', '.join(labels)}",
                "envs",
                "methods",
                k,
            )

    report = data.get("report", {})
    if not isinstance(report, dict):
        r.fail("report", "must be a table with planner and learned", None, "report")
    r.check_keys(report, _REPORT_FIELDS, "report.", "report")
    labels = [label for label, _ in methods]
    paired: dict[str, str | None] = {}
    for key in ("planner", "learned"):
        value = report.get(key)
        if value is not None and value not in labels:
            r.fail(
                f"report.{key}",
                f"{value!r} is not a method label of this file ({', '.join(labels)})",
                "report",
                key,
            )
        paired[key] = value
    if (paired["planner"] is None) != (paired["learned"] is None):
        r.fail("report", "give both planner and learned, or neither", "report", "")

    sizes_raw = data.get("sizes")
    if not isinstance(sizes_raw, dict) or not sizes_raw:
        r.fail(
            "sizes",
            "missing; add [sizes.quick] (and paper, full) with maps and runs",
            None,
            "sizes",
        )
    sizes = []
    for name, table in sizes_raw.items():
        section = f"sizes.{name}"
        if name not in SIZES:
            close = difflib.get_close_matches(name, SIZES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            r.fail(section, f"unknown size{hint}; sizes are {', '.join(SIZES)}", section, "")
        if not isinstance(table, dict):
            r.fail(section, "must be a table with maps and runs", None, name)
        r.check_keys(table, _SIZE_FIELDS, f"{section}.", section)
        sizes.append(
            (
                name,
                Size(
                    r.integer(table, "maps", 1, None, section),
                    r.integer(table, "runs", 1, None, section),
                ),
            )
        )

    return Experiment(
        name=r.string(data, "name", path.stem, None),
        description=r.string(data, "description", "-", None),
        base_seed=r.integer(data, "base_seed", 0, 0, None),
        output_dir=r.string(data, "output_dir", f"runs/{path.stem}", None),
        record_episodes=r.integer(data, "record_episodes", 0, 0, None),
        chunk_episodes=r.integer(data, "chunk_episodes", 1, 200, None),
        envs=tuple(envs),
        methods=tuple(methods),
        sizes=tuple(sizes),
        planner=paired["planner"],
        learned=paired["learned"],
        path=str(path),
    )
