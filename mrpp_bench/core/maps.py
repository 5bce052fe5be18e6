"""Grid maps: the model, generators, ASCII text and MovingAI `.map` / `.scen` files.

Cells are addressed as ``(row, col)`` with row 0 at the top. A map is only its static obstacles;
robots, goals and moving obstacles belong to a scenario.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrpp_bench.core.files import atomic_output
from mrpp_bench.core.search import connected_components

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


def keep_largest_component(grid: GridMap) -> GridMap:
    """The map with every free cell outside its largest 4-connected free component blocked.

    Ties between components of the same size go to the one whose first cell (row-major) comes
    first, so the result is a function of the map alone.
    """
    labels, count = connected_components(grid.obstacles)
    if count <= 1:
        return grid
    flat = labels.ravel()
    sizes = np.bincount(flat[flat >= 0], minlength=count)
    keep = int(np.argmax(sizes))  # first of the largest: labels follow row-major order
    return GridMap(labels != keep, name=grid.name)


def _fit_lattice(length: int, pitch: int, wall: int) -> int:
    """How many corridor cells of pitch ``pitch`` fit in ``length`` with a wall on both ends."""
    return max((length - wall) // pitch, 0)


def maze_map(
    rng: np.random.Generator,
    height: int,
    width: int,
    corridor_width: int = 1,
    wall_width: int = 1,
) -> GridMap:
    """A perfect maze (one path between any two cells) with corridors ``corridor_width`` wide.

    The map is a lattice of ``corridor_width``-wide square chambers separated by walls
    ``wall_width`` thick; a depth-first random walk (recursive backtracker) over the lattice,
    driven by ``rng``, knocks out the walls it crosses, so the free cells form a tree of
    corridors: one connected component. Rows and columns left over where the lattice does not
    divide the map are walls.

    Raises:
        ValueError: if the map is too small for two chambers, or a width is below 1.
    """
    if corridor_width < 1 or wall_width < 1:
        raise ValueError(
            f"corridor_width and wall_width must be >= 1, got {corridor_width}, {wall_width}"
        )
    pitch = corridor_width + wall_width
    rows, cols = _fit_lattice(height, pitch, wall_width), _fit_lattice(width, pitch, wall_width)
    if rows * cols < 2:
        raise ValueError(
            f"a {height}x{width} maze with corridor_width={corridor_width} and wall_width="
            f"{wall_width} holds fewer than 2 chambers: use a larger map or narrower corridors"
        )
    grid = np.ones((height, width), dtype=bool)

    def chamber(r: int, c: int) -> tuple[slice, slice]:
        top, left = wall_width + r * pitch, wall_width + c * pitch
        return slice(top, top + corridor_width), slice(left, left + corridor_width)

    for r in range(rows):
        for c in range(cols):
            grid[chamber(r, c)] = False
    visited = np.zeros((rows, cols), dtype=bool)
    stack = [(int(rng.integers(rows)), int(rng.integers(cols)))]
    visited[stack[0]] = True
    while stack:
        r, c = stack[-1]
        options = [
            (r + dr, c + dc)
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
            if 0 <= r + dr < rows and 0 <= c + dc < cols and not visited[r + dr, c + dc]
        ]
        if not options:
            stack.pop()
            continue
        nr, nc = options[int(rng.integers(len(options)))]
        visited[nr, nc] = True
        # Open the wall between the two chambers (the span of both, along the move).
        (r0, r1), (c0, c1) = sorted((r, nr)), sorted((c, nc))
        top, left = wall_width + r0 * pitch, wall_width + c0 * pitch
        bottom = wall_width + r1 * pitch + corridor_width
        right = wall_width + c1 * pitch + corridor_width
        grid[top:bottom, left:right] = False
        stack.append((nr, nc))
    return GridMap(grid, name=f"maze-w{corridor_width}")


def warehouse_map(
    rng: np.random.Generator,
    height: int,
    width: int,
    shelf_length: int = 8,
    shelf_depth: int = 2,
    aisle_width: int = 1,
    band_width: int = 4,
) -> GridMap:
    """Rows of shelf blocks with aisles between them, and free bands at the left and right sides.

    Shelf blocks are ``shelf_depth`` rows by ``shelf_length`` columns, laid out on a lattice
    with ``aisle_width``-wide aisles between blocks and around the shelf area; the first and
    last ``band_width`` columns are free (the bands where robots start and end: see
    ``warehouse_endpoints``). The layout is fixed by its parameters (``rng`` is taken for the
    generators' common signature and not drawn from); every free cell connects through the
    aisles.

    Raises:
        ValueError: if no shelf block fits between the bands, or a size is below 1.
    """
    del rng  # the layout is deterministic; the scenario draws starts and goals
    for name, value in (
        ("shelf_length", shelf_length),
        ("shelf_depth", shelf_depth),
        ("aisle_width", aisle_width),
        ("band_width", band_width),
    ):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    inner_left, inner_right = band_width + aisle_width, width - band_width - aisle_width
    blocks_c = max((inner_right - inner_left + aisle_width) // (shelf_length + aisle_width), 0)
    blocks_r = max((height - aisle_width) // (shelf_depth + aisle_width), 0)
    if blocks_c < 1 or blocks_r < 1:
        raise ValueError(
            f"no {shelf_depth}x{shelf_length} shelf block fits a {height}x{width} warehouse "
            f"with band_width={band_width} and aisle_width={aisle_width}: use a larger map, "
            "shorter shelves or narrower bands"
        )
    grid = np.zeros((height, width), dtype=bool)
    # Centre the shelf area between the bands and vertically.
    span_c = blocks_c * (shelf_length + aisle_width) - aisle_width
    span_r = blocks_r * (shelf_depth + aisle_width) - aisle_width
    left0 = inner_left + (inner_right - inner_left - span_c) // 2
    top0 = (height - span_r) // 2
    for i in range(blocks_r):
        top = top0 + i * (shelf_depth + aisle_width)
        for j in range(blocks_c):
            left = left0 + j * (shelf_length + aisle_width)
            grid[top : top + shelf_depth, left : left + shelf_length] = True
    return GridMap(grid, name=f"warehouse-{shelf_depth}x{shelf_length}")


def warehouse_endpoints(height: int, width: int, band_width: int) -> np.ndarray:
    """Boolean ``(H, W)`` mask of the side bands, where warehouse robots start and end."""
    mask = np.zeros((height, width), dtype=bool)
    mask[:, :band_width] = True
    mask[:, width - band_width :] = True
    return mask


def rooms_map(
    rng: np.random.Generator,
    height: int,
    width: int,
    room_size: int = 7,
    door_width: int = 1,
) -> GridMap:
    """A grid of square rooms ``room_size`` cells wide, walls one cell thick between them, and
    one door ``door_width`` wide in every wall two rooms share, at an offset drawn from ``rng``.

    Every room opens to each neighbour, so the free cells are one connected component. Rows and
    columns left over where the room lattice does not divide the map are walls.

    Raises:
        ValueError: if fewer than two rooms fit, or the door is wider than a room.
    """
    if room_size < 1 or not 1 <= door_width <= room_size:
        raise ValueError(
            f"need room_size >= 1 and 1 <= door_width <= room_size, got {room_size}, {door_width}"
        )
    pitch = room_size + 1
    rows, cols = _fit_lattice(height, pitch, 1), _fit_lattice(width, pitch, 1)
    if rows * cols < 2:
        raise ValueError(
            f"fewer than 2 rooms of size {room_size} fit a {height}x{width} map: use a larger "
            "map or smaller rooms"
        )
    grid = np.ones((height, width), dtype=bool)
    for r in range(rows):
        for c in range(cols):
            top, left = 1 + r * pitch, 1 + c * pitch
            grid[top : top + room_size, left : left + room_size] = False
    offsets = room_size - door_width + 1
    for r in range(rows):
        for c in range(cols):
            top, left = 1 + r * pitch, 1 + c * pitch
            if c + 1 < cols:  # door in the wall to the right
                k = top + int(rng.integers(offsets))
                grid[k : k + door_width, left + room_size] = False
            if r + 1 < rows:  # door in the wall below
                k = left + int(rng.integers(offsets))
                grid[top + room_size, k : k + door_width] = False
    return GridMap(grid, name=f"rooms-{room_size}-d{door_width}")


def to_movingai(grid: GridMap) -> str:
    """The map as MovingAI ``.map`` text (``type octile`` header, ``.`` free, ``@`` blocked)."""
    rows = "\n".join("".join("@" if v else "." for v in row) for row in grid.obstacles)
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n{rows}\n"


def save_movingai_map(grid: GridMap, path: str | Path) -> Path:
    """Write ``grid`` as a MovingAI ``.map`` file (atomically: whole or not at all)."""
    path = Path(path)
    with atomic_output(path) as tmp:
        tmp.write_text(to_movingai(grid), encoding="utf-8")
    return path
