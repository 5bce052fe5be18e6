"""Grid maps: the model, generators, ASCII text and MovingAI `.map` / `.scen` files.

Cells are addressed as ``(row, col)`` with row 0 at the top. A map is only its static obstacles;
robots, goals and moving obstacles belong to a scenario.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

Cell = tuple[int, int]

#: Characters read as free / blocked in ASCII maps (`#` and `@` block, `.` is free).
ASCII_FREE = frozenset(".")
ASCII_BLOCKED = frozenset("#@")
#: MovingAI terrain codes: `.` and `G` are passable, `@ O T S W` are blocked.
MOVINGAI_FREE = frozenset(".G")
MOVINGAI_BLOCKED = frozenset("@OTSW")


class MapFormatError(ValueError):
    """A map or scenario file (or text) is malformed; the message names the line."""


@dataclass(frozen=True, eq=False)
class GridMap:
    """A static grid map.

    Attributes:
        obstacles: Read-only boolean array of shape ``(H, W)``; True marks a static obstacle.
        name: A label for reports (file name or generator description).
    """

    obstacles: np.ndarray
    name: str = "map"

    def __post_init__(self) -> None:
        grid = np.array(self.obstacles, dtype=bool, copy=True)
        if grid.ndim != 2 or grid.shape[0] < 1 or grid.shape[1] < 1:
            raise ValueError(f"obstacles must be a non-empty 2-D array, got shape {grid.shape}")
        grid.setflags(write=False)
        object.__setattr__(self, "obstacles", grid)

    @property
    def height(self) -> int:
        return int(self.obstacles.shape[0])

    @property
    def width(self) -> int:
        return int(self.obstacles.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def is_free(self, cell: Cell) -> bool:
        """True if ``cell`` is inside the map and not a static obstacle."""
        r, c = cell
        return 0 <= r < self.height and 0 <= c < self.width and not self.obstacles[r, c]

    def to_ascii(self) -> str:
        """The map as ASCII text (`#` obstacle, `.` free), one line per row."""
        return "\n".join("".join("#" if v else "." for v in row) for row in self.obstacles)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, GridMap) and np.array_equal(self.obstacles, other.obstacles)

    def __hash__(self) -> int:
        return hash((self.shape, self.obstacles.tobytes()))


def load_ascii_map(text: str, name: str = "ascii") -> GridMap:
    """Parse an ASCII map: one line per row, `.` free, `#` or `@` obstacle.

    Leading and trailing blank lines and surrounding whitespace on each line are ignored.

    Raises:
        MapFormatError: on an unknown character or rows of different widths (names the line).
    """
    lines = [line.strip() for line in text.strip("\n").splitlines()]
    lines = [line for line in lines if line]
    if not lines:
        raise MapFormatError("ASCII map is empty: give one line of '.', '#' or '@' per row")
    width = len(lines[0])
    grid = np.zeros((len(lines), width), dtype=bool)
    for r, line in enumerate(lines):
        if len(line) != width:
            raise MapFormatError(
                f"ASCII map line {r + 1} has {len(line)} cells, expected {width} like line 1"
            )
        for c, ch in enumerate(line):
            if ch in ASCII_BLOCKED:
                grid[r, c] = True
            elif ch not in ASCII_FREE:
                raise MapFormatError(
                    f"ASCII map line {r + 1}, column {c + 1}: unknown character {ch!r}; "
                    "use '.' for free cells and '#' or '@' for obstacles"
                )
    return GridMap(grid, name=name)


def _read_text(path: Path, what: str) -> str:
    """The file's text; a file that is not text raises ``MapFormatError`` naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise MapFormatError(
            f"{path}: not a text MovingAI {what} file (byte {err.start} is not UTF-8 text); "
            f"give the plain-text {what} file"
        ) from err


def _split_header(path: Path, lines: list[str]) -> tuple[int, int, int]:
    """``(height, width, index of the first map row)`` from a MovingAI map's header."""
    header: dict[str, str] = {}
    line_no = 0
    for line_no, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line == "map":
            break
        key, _, value = line.partition(" ")
        if key not in ("type", "height", "width"):
            raise MapFormatError(
                f"{path}:{line_no}: unexpected header line {line!r}; a MovingAI map starts with "
                "'type octile', 'height H', 'width W', 'map'"
            )
        header[key] = value.strip()
    else:
        raise MapFormatError(f"{path}: no 'map' line found; the header must end with 'map'")
    for key in ("height", "width"):
        if key not in header or not header[key].isdigit() or int(header[key]) < 1:
            raise MapFormatError(f"{path}: header needs a positive integer '{key}' before 'map'")
    return int(header["height"]), int(header["width"]), line_no


def read_movingai_size(path: str | Path) -> tuple[int, int]:
    """``(height, width)`` from a MovingAI ``.map`` file's header (the rows are not read).

    Raises:
        MapFormatError: as ``load_movingai_map`` does for the header.
        FileNotFoundError: if the file does not exist.
    """
    path = Path(path)
    header: list[str] = []
    with path.open("rb") as file:
        # The header is a few short lines: never read far into a file that is not a map.
        for _ in range(16):
            raw = file.readline(4096)
            if not raw:
                break
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as err:
                raise MapFormatError(
                    f"{path}: not a text MovingAI map file (line {len(header) + 1} is not "
                    "UTF-8 text); give the plain-text .map file"
                ) from err
            header.append(line)
            if line.strip() == "map":
                break
    height, width, _ = _split_header(path, header)
    return height, width


def load_movingai_map(path: str | Path) -> GridMap:
    """Read a MovingAI ``.map`` file (header ``type``, ``height``, ``width``, ``map``).

    Raises:
        MapFormatError: on a file that is not text, a malformed header, wrong row count or
            width, or an unknown terrain character; the message gives the file and line number.
        FileNotFoundError: if the file does not exist.
    """
    path = Path(path)
    lines = _read_text(path, "map").splitlines()
    height, width, line_no = _split_header(path, lines)
    rows = lines[line_no : line_no + height]
    if len(rows) < height:
        raise MapFormatError(
            f"{path}: header says height {height} but only {len(rows)} map rows follow "
            f"(lines {line_no + 1}..{line_no + len(rows)})"
        )
    grid = np.zeros((height, width), dtype=bool)
    for r, raw in enumerate(rows):
        file_line = line_no + 1 + r
        row = raw.rstrip("\r\n")
        if len(row) != width:
            raise MapFormatError(
                f"{path}:{file_line}: map row has {len(row)} cells, header says width {width}"
            )
        for c, ch in enumerate(row):
            if ch in MOVINGAI_BLOCKED:
                grid[r, c] = True
            elif ch not in MOVINGAI_FREE:
                raise MapFormatError(
                    f"{path}:{file_line}, column {c + 1}: unknown terrain {ch!r}; "
                    "passable is '.' or 'G', blocked is one of '@OTSW'"
                )
    return GridMap(grid, name=path.stem)


@dataclass(frozen=True)
class ScenarioEntry:
    """One line of a MovingAI ``.scen`` file, with cells as ``(row, col)``.

    In the file x is the column and y the row; ``optimal_length`` is the 8-connected octile
    distance (no corner cutting).
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: Cell
    goal: Cell
    optimal_length: float


def load_movingai_scen(path: str | Path) -> list[ScenarioEntry]:
    """Read a MovingAI ``.scen`` file (``version 1`` then tab-separated entries).

    Raises:
        MapFormatError: on a file that is not text, or a line that does not have 9 fields of the
            right types (names the file and line).
    """
    path = Path(path)
    entries: list[ScenarioEntry] = []
    for line_no, raw in enumerate(_read_text(path, "scenario (.scen)").splitlines(), start=1):
        line = raw.strip()
        if not line or (line_no == 1 and line.startswith("version")):
            continue
        fields = raw.split("\t") if "\t" in raw else raw.split()
        if len(fields) != 9:
            raise MapFormatError(
                f"{path}:{line_no}: expected 9 fields (bucket, map, width, height, start x, "
                f"start y, goal x, goal y, optimal length), got {len(fields)}"
            )
        try:
            bucket, width, height = int(fields[0]), int(fields[2]), int(fields[3])
            sx, sy, gx, gy = (int(v) for v in fields[4:8])
            optimal = float(fields[8])
        except ValueError as err:
            raise MapFormatError(f"{path}:{line_no}: bad number in scenario line: {err}") from err
        entries.append(
            ScenarioEntry(
                bucket=bucket,
                map_name=fields[1],
                width=width,
                height=height,
                start=(sy, sx),
                goal=(gy, gx),
                optimal_length=optimal,
            )
        )
    return entries


def open_map(height: int, width: int) -> GridMap:
    """A map with no obstacles."""
    return GridMap(np.zeros((height, width), dtype=bool), name=f"open-{height}x{width}")


def random_density_map(
    rng: np.random.Generator, height: int, width: int, density: float
) -> GridMap:
    """Each cell is an obstacle independently with probability ``density``."""
    if not 0.0 <= density < 1.0:
        raise ValueError(f"density must be in [0, 1), got {density}")
    return GridMap(rng.random((height, width)) < density, name=f"density-{density:g}")


def random_blocks_map(
    rng: np.random.Generator,
    height: int,
    width: int,
    min_blocks: int,
    max_blocks: int,
    min_size: int = 1,
    max_size: int = 3,
) -> GridMap:
    """Rectangular obstacle blocks: a uniform count in ``[min_blocks, max_blocks]``, each block
    ``h x w`` with sides uniform in ``[min_size, max_size]``, top-left corner uniform where the
    block fits. Blocks may overlap (the study's maps do)."""
    if not 0 <= min_blocks <= max_blocks:
        raise ValueError(f"need 0 <= min_blocks <= max_blocks, got {min_blocks}, {max_blocks}")
    if not 1 <= min_size <= max_size:
        raise ValueError(f"need 1 <= min_size <= max_size, got {min_size}, {max_size}")
    grid = np.zeros((height, width), dtype=bool)
    count = int(rng.integers(min_blocks, max_blocks + 1))
    sizes = rng.integers(min_size, max_size + 1, size=(count, 2))
    for bh, bw in sizes:
        bh, bw = min(int(bh), height), min(int(bw), width)
        r = int(rng.integers(0, height - bh + 1))
        c = int(rng.integers(0, width - bw + 1))
        grid[r : r + bh, c : c + bw] = True
    return GridMap(grid, name=f"blocks-{count}")
