"""The campaign file: a base scenario, the axes to vary, criteria, what to keep, the report.

A campaign is a TOML file (docs/campaigns.md) with these tables::

    [campaign]   name, description, base (a scenario: built-in name or a path relative
                 to the campaign file), scheduler (tcp://HOST:8786; '' = a local cluster)
    [set]        scenario keys given the same value in every run
    [[axis]]     one varied key (or linked keys varied together) and its values:
                 grid — values = [...], linspace = [lo, hi, n], range = [start, stop(, step)];
                 sampled — uniform = [lo, hi], integers = [lo, hi], choice = [...];
                 the fault catalogue — key = "fault", catalogue = GLOB, start_s = [...]
                 (:mod:`.fault_axis`: two axes, fault and fault.start_s, and the criterion
                 as_documented)
    [sampling]   method ("random" or "latin-hypercube"), count, seed: how the sampled axes
                 are drawn (their design is crossed with the grid)
    [criteria]   name = "expression over summary keys" (:mod:`.criteria`)
    [keep]       recordings / figures: "none", "failed" or "all"; limit
    [report]     metrics: the summary keys the report plots
    [[expect]]   a claim on a metric's shape along an axis ("flat", "grows", "shrinks")

Everything is checked when the file is loaded, and every refusal is one
:class:`~hil_bridge.errors.ScenarioError` line naming the file, the key, the value and what
is allowed. The campaign owns the run's outputs: ``output.*`` cannot be set or varied.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from hil_bridge import config
from hil_bridge.campaign import criteria, fault_axis
from hil_bridge.config import PARAMS_BY_KEY, ParamValue
from hil_bridge.config.loader import NAME_RE
from hil_bridge.errors import ScenarioError

TABLES = ("campaign", "set", "axis", "sampling", "criteria", "keep", "report", "expect")
CAMPAIGN_KEYS = ("name", "description", "base", "scheduler")
GRID_KINDS = ("values", "linspace", "range")  # and fault_axis.KIND, the catalogue
SAMPLED_KINDS = ("uniform", "integers", "choice")
SAMPLING_METHODS = ("random", "latin-hypercube")
KEEP_WHEN = ("none", "failed", "all")
SHAPES = ("flat", "grows", "shrinks")
OWNED_PREFIXES = ("output.",)  # the campaign decides what a run writes
SEED_KEY = "seed"
MAX_ROWS = 1_000_000  # a design larger than this is surely a mistake
MAX_LINSPACE = 10_000  # points of one linspace axis
DEFAULT_KEEP_LIMIT = 20  # runs whose recordings or figures are kept, at most
DEFAULT_METRICS = ("rms_settled.x", "rms_settled.y", "rms_settled.z", "rms_settled.theta")
SCHEDULER_RE = re.compile(r"(tcp|tls|inproc|ucx|ws|wss)://\S+")
CRITERION_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
PACKAGE_DIR = "campaigns"  # the built-in campaigns, in the hil_bridge package


AnyCriterion = criteria.Criterion | fault_axis.Reaction


@dataclass(frozen=True, slots=True)
class Axis:
    """One varied key, or several linked keys varied together.

    ``points`` are the values of a grid axis (or the options of ``choice``), each a tuple
    with one value per key; ``low``/``high`` bound ``uniform`` and ``integers``. A catalogue
    axis (kind ``catalogue``) has the entries' names as its points; its start times are the
    next axis, ``fault.start_s``.
    """

    keys: tuple[str, ...]
    kind: str
    points: tuple[tuple[ParamValue, ...], ...] = ()
    low: float = 0.0
    high: float = 0.0

    @property
    def sampled(self) -> bool:
        """Drawn by the sampling design rather than gridded."""
        return self.kind in SAMPLED_KINDS

    @property
    def label(self) -> str:
        """The axis's name in tables and figures (linked keys joined by '+')."""
        return "+".join(self.keys)

    @property
    def numeric(self) -> bool:
        """One key whose values are numbers (it can be plotted along)."""
        if len(self.keys) != 1:
            return False
        if self.kind in ("uniform", "integers"):
            return True
        return all(
            isinstance(p[0], int | float) and not isinstance(p[0], bool) for p in self.points
        )


@dataclass(frozen=True, slots=True)
class Sampling:
    """How the sampled axes are drawn: ``count`` points, from their own seed."""

    method: str
    count: int
    seed: int


@dataclass(frozen=True, slots=True)
class Keep:
    """Which runs get their recordings and figures kept, and how many at most."""

    recordings: str = "none"
    figures: str = "none"
    limit: int = DEFAULT_KEEP_LIMIT

    def wanted(self, passed: bool | None) -> tuple[bool, bool]:
        """(recordings, figures) for a run that passed (True) or did not."""

        def want(when: str) -> bool:
            return when == "all" or (when == "failed" and passed is not True)

        return want(self.recordings), want(self.figures)


@dataclass(frozen=True, slots=True)
class Expectation:
    """A claim on the shape of ``metric`` along the axis key ``along``, in rows ``where``.

    The medians of the metric at each value of the axis are compared: ``flat`` holds when
    they lie within ``spread`` (metric units) and within a factor ``ratio`` of each other
    (each bound only where given); ``grows`` (``shrinks``) when the median at the largest
    value is at least ``factor`` times (at most 1/``factor`` of) the median at the smallest.
    """

    claim: str
    metric: str
    along: str
    where: criteria.Criterion | None
    shape: str
    spread: float | None = None
    ratio: float | None = None
    factor: float | None = None


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """A checked campaign file (the design is built from it by :mod:`.design`)."""

    name: str
    description: str
    source: str  # a built-in name or the file's path
    text: str  # the TOML text, kept beside the results
    base: str  # the base scenario as written
    base_dir: Path | None  # the folder a relative base is read from (None: built-in)
    scheduler: str
    settings: dict[str, ParamValue]
    axes: tuple[Axis, ...]
    sampling: Sampling | None
    criteria: tuple[AnyCriterion, ...]
    keep: Keep
    metrics: tuple[str, ...]
    expectations: tuple[Expectation, ...]

    def axis_keys(self) -> list[str]:
        """Every varied key, in the axes' order."""
        return [k for a in self.axes for k in a.keys]

    def catalogue_axis(self) -> Axis | None:
        """The catalogue axis (``fault`` from the catalogue), if the campaign has one."""
        return next((a for a in self.axes if a.kind == fault_axis.KIND), None)

    def recordings_needed(self) -> set[str]:
        """The baseline recordings its replay faults need (``tlog``, ``log``)."""
        axis = self.catalogue_axis()
        if axis is None:
            return set()
        return fault_axis.recordings_needed(tuple(str(p[0]) for p in axis.points))

    def base_scenario(self) -> str:
        """What :func:`hil_bridge.config.load` is given for the base scenario."""
        if self.base_dir is None:
            return self.base
        path = Path(self.base)
        candidate = path if path.is_absolute() else self.base_dir / path
        if candidate.exists() or self.base not in config.builtin_names():
            return str(candidate)
        return self.base


# --- loading ---------------------------------------------------------------------------------


def builtin_names() -> list[str]:
    """Names of the campaigns shipped with the package."""
    root = resources.files("hil_bridge") / PACKAGE_DIR
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str) -> CampaignSpec:
    """A built-in campaign by name, or a campaign TOML file by path, checked."""
    path = Path(name_or_path)
    names = builtin_names()
    if name_or_path in names and not path.exists():
        res = resources.files("hil_bridge") / PACKAGE_DIR / f"{name_or_path}.toml"
        return parse(res.read_text(encoding="utf-8"), name_or_path, None, name_or_path)
    if not path.is_file():
        raise ScenarioError(
            "campaign",
            name_or_path,
            f"a built-in campaign ({', '.join(names) or 'none'}) or an existing .toml file",
        )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            "campaign", str(path), f"a UTF-8 text file (byte {exc.start} is not UTF-8)"
        ) from exc
    except OSError as exc:
        raise ScenarioError("campaign", str(path), f"a readable file ({exc.strerror})") from exc
    return parse(text, str(path), path.resolve().parent, path.stem)


def parse(text: str, source: str, base_dir: Path | None, default_name: str) -> CampaignSpec:
    """Check a campaign's TOML text; ``base_dir`` is where a relative base is read from."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("campaign", source, f"valid TOML ({exc})") from exc
    except RecursionError as exc:
        raise ScenarioError("campaign", source, "TOML nested less deeply") from exc
    _only(table, TABLES, "", source)
    head = _table(table, "campaign", source)
    _only(head, CAMPAIGN_KEYS, "campaign.", source)
    name = _string(head, "campaign.name", default_name, source)
    if not NAME_RE.fullmatch(name):
        raise ScenarioError(
            "campaign.name", name, "a slug of letters, digits, '.', '_' or '-'", source
        )
    if "base" not in head:
        raise ScenarioError(
            "campaign.base", "(missing)", "the base scenario: a built-in name or a path", source
        )
    base = _string(head, "campaign.base", "", source)
    scheduler = _string(head, "campaign.scheduler", "", source)
    check_scheduler(scheduler, f"{source}: campaign.scheduler")
    settings = _settings(_table(table, "set", source), source)
    axes = _axes(table.get("axis", []), settings, source)
    sampling = _sampling(table.get("sampling"), axes, source)
    crits = _criteria(_table(table, "criteria", source), axes, source)
    keep = _keep(_table(table, "keep", source), source)
    report = _table(table, "report", source)
    _only(report, ("metrics",), "report.", source)
    metrics = _metrics(report.get("metrics", list(DEFAULT_METRICS)), source)
    expectations = _expectations(table.get("expect", []), axes, source)
    return CampaignSpec(
        name=name,
        description=_string(head, "campaign.description", "", source),
        source=source,
        text=text,
        base=base,
        base_dir=base_dir,
        scheduler=scheduler,
        settings=settings,
        axes=axes,
        sampling=sampling,
        criteria=crits,
        keep=keep,
        metrics=metrics,
        expectations=expectations,
    )


def check_scheduler(address: str, where: str) -> None:
    """'' (a local cluster) or a scheduler address such as tcp://HOST:8786."""
    if address and not SCHEDULER_RE.fullmatch(address):
        raise ScenarioError(
            "scheduler",
            address,
            "'' (a local cluster) or a Dask scheduler address such as tcp://HOST:8786",
            where,
        )


# --- the sections ----------------------------------------------------------------------------


def _only(table: Mapping[str, Any], allowed: Sequence[str], prefix: str, where: str) -> None:
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=2)
            hint = f"did you mean {', '.join(close)}? " if close else ""
            raise ScenarioError(
                f"{prefix}{key}",
                "(unknown key)",
                f"{hint}one of {', '.join(allowed)}",
                where,
            )


def _table(table: Mapping[str, Any], name: str, where: str) -> dict[str, Any]:
    value = table.get(name, {})
    if not isinstance(value, dict):
        raise ScenarioError(name, value, f"a table [{name}]", where)
    return value


def _string(table: Mapping[str, Any], key: str, default: str, where: str) -> str:
    value = table.get(key.rsplit(".", 1)[-1], default)
    if not isinstance(value, str):
        raise ScenarioError(key, value, "a string", where)
    return value


def _flat_keys(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted keys (a table that is itself a declared key stays whole)."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and dotted not in PARAMS_BY_KEY:
            flat.update(_flat_keys(value, dotted + "."))
        else:
            flat[dotted] = value
    return flat


def _campaign_key(key: str, where: str, place: str) -> None:
    if key.startswith(OWNED_PREFIXES):
        raise ScenarioError(
            key,
            "(set by the campaign)",
            "a key the campaign does not own: its [keep] table decides what runs write",
            f"{where}: {place}",
        )


def _settings(table: Mapping[str, Any], where: str) -> dict[str, ParamValue]:
    settings: dict[str, ParamValue] = {}
    for key, value in _flat_keys(table).items():
        _campaign_key(key, where, "[set]")
        settings[key] = config.validate_value(key, value, f"{where}: [set]")
    return settings


def _number_list(value: object, key: str, length: int, where: str) -> list[float]:
    if (
        not isinstance(value, list)
        or len(value) != length
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise ScenarioError(key, value, f"a list of {length} finite numbers", where)
    return [float(v) if isinstance(v, float) else v for v in value]


def _grid_points(
    axis: Mapping[str, Any], kind: str, keys: tuple[str, ...], where: str
) -> list[Any]:
    raw = axis[kind]
    if kind in {"values", "choice"}:
        if not isinstance(raw, list) or not raw:
            raise ScenarioError(kind, raw, "a non-empty list of values", where)
        return raw
    if len(keys) != 1:
        raise ScenarioError(kind, raw, "values = [...] or choice = [...] for linked keys", where)
    if kind == "linspace":
        lo, hi, n = _number_list(raw, kind, 3, where)
        if not isinstance(n, int) or not 2 <= n <= MAX_LINSPACE or not lo < hi:
            raise ScenarioError(
                kind, raw, f"[lo, hi, n] with lo < hi and an integer n in 2..{MAX_LINSPACE}", where
            )
        kind_of = PARAMS_BY_KEY[keys[0]].kind
        if kind_of is not float:
            raise ScenarioError(
                kind, raw, "a key that takes a number (use range for integers)", where
            )
        return [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    # range
    if (
        not isinstance(raw, list)
        or len(raw) not in (2, 3)
        or not all(isinstance(v, int) and not isinstance(v, bool) for v in raw)
    ):
        raise ScenarioError(kind, raw, "[start, stop] or [start, stop, step] of integers", where)
    points = list(range(*raw))
    if not points or len(points) > MAX_ROWS:
        raise ScenarioError(kind, raw, f"a range of 1 to {MAX_ROWS} integers", where)
    return points


def _catalogue_axis(axis: Mapping[str, Any], at: str) -> tuple[Axis, ...]:
    """``key = "fault"``, ``catalogue = GLOB``, ``start_s = [...]``: the entries, the starts."""
    _only(axis, fault_axis.TABLE_KEYS, "axis.", at)
    if axis.get("key") != fault_axis.FAULT_KEY:
        raise ScenarioError(
            "axis.key", axis.get("key"), f"{fault_axis.FAULT_KEY!r} with catalogue = ...", at
        )
    if "start_s" not in axis:
        raise ScenarioError(
            "axis.start_s", "(missing)", "the fault's start times [s], e.g. [10.0, 25.0]", at
        )
    names = fault_axis.entry_names(axis[fault_axis.KIND], at)
    starts = fault_axis.start_times(axis["start_s"], at)
    return (
        Axis((fault_axis.FAULT_KEY,), fault_axis.KIND, tuple((n,) for n in names)),
        Axis((fault_axis.START_KEY,), "values", tuple((t,) for t in starts)),
    )


def _axis(n: int, axis: object, where: str) -> tuple[Axis, ...]:
    at = f"{where}: axis {n + 1}"
    if not isinstance(axis, dict):
        raise ScenarioError("axis", axis, "[[axis]] tables with key = ... and values", at)
    if fault_axis.KIND in axis:
        return _catalogue_axis(axis, at)
    kinds = [k for k in (*GRID_KINDS, *SAMPLED_KINDS) if k in axis]
    _only(axis, ("key", *GRID_KINDS, *SAMPLED_KINDS, fault_axis.KIND), "axis.", at)
    raw_keys = axis.get("key")
    keys = tuple(raw_keys) if isinstance(raw_keys, list) else (raw_keys,)
    if not keys or not all(isinstance(k, str) for k in keys) or len(set(keys)) != len(keys):
        raise ScenarioError(
            "axis.key", raw_keys, "a scenario key, or a list of distinct keys varied together", at
        )
    for key in keys:
        if key not in PARAMS_BY_KEY:
            config.validate_value(key, None, at)  # the did-you-mean refusal
        _campaign_key(key, where, f"axis {n + 1}")
    if len(kinds) != 1:
        raise ScenarioError(
            "axis",
            "+".join(keys),
            f"exactly one of {', '.join((*GRID_KINDS, *SAMPLED_KINDS))} (found "
            f"{', '.join(kinds) or 'none'})",
            at,
        )
    kind = kinds[0]
    at = f"{where}: axis {'+'.join(keys)}"
    if kind in ("uniform", "integers"):
        if len(keys) != 1:
            raise ScenarioError(kind, axis[kind], "choice = [...] for linked keys", at)
        lo, hi = _number_list(axis[kind], kind, 2, at)
        p = PARAMS_BY_KEY[keys[0]]
        want = float if kind == "uniform" else int
        if p.kind is not want:
            other = "integers" if kind == "uniform" else "uniform"
            raise ScenarioError(kind, axis[kind], f"a key of that type (use {other})", at)
        if want is int and not (isinstance(lo, int) and isinstance(hi, int)):
            raise ScenarioError(kind, axis[kind], "[lo, hi] of integers", at)
        if not lo < hi:
            raise ScenarioError(kind, axis[kind], "[lo, hi] with lo < hi", at)
        for bound in (lo, hi):
            config.validate_value(keys[0], bound, at)
        return (Axis(keys, kind, (), float(lo), float(hi)),)
    points: list[tuple[ParamValue, ...]] = []
    for value in _grid_points(axis, kind, keys, at):
        if len(keys) > 1 and (not isinstance(value, list) or len(value) != len(keys)):
            raise ScenarioError(kind, value, f"a list of {len(keys)} values, one per key", at)
        parts = value if len(keys) > 1 else [value]
        point = tuple(config.validate_value(k, v, at) for k, v in zip(keys, parts, strict=True))
        if point in points:
            raise ScenarioError(kind, value, "distinct values (this one is repeated)", at)
        points.append(point)
    return (Axis(keys, kind, tuple(points)),)


def _axes(raw: object, settings: Mapping[str, Any], where: str) -> tuple[Axis, ...]:
    if not isinstance(raw, list):
        raise ScenarioError("axis", raw, "[[axis]] tables (an array of tables)", where)
    axes = tuple(axis for n, a in enumerate(raw) for axis in _axis(n, a, where))
    if sum(a.kind == fault_axis.KIND for a in axes) > 1:
        raise ScenarioError("axis.catalogue", "(twice)", "one catalogue axis", where)
    seen: set[str] = set()
    for a in axes:
        for key in a.keys:
            if key in seen:
                raise ScenarioError("axis.key", key, "a key varied by one axis only", where)
            if key in settings:
                raise ScenarioError("axis.key", key, "a key that [set] does not also fix", where)
            seen.add(key)
    return axes


def _sampling(raw: object, axes: tuple[Axis, ...], where: str) -> Sampling | None:
    sampled = [a.label for a in axes if a.sampled]
    if raw is None:
        if sampled:
            raise ScenarioError(
                "sampling",
                "(missing)",
                f"a [sampling] table (method, count, seed) for the sampled axes "
                f"{', '.join(sampled)}",
                where,
            )
        return None
    if not isinstance(raw, dict):
        raise ScenarioError("sampling", raw, "a table [sampling]", where)
    _only(raw, ("method", "count", "seed"), "sampling.", where)
    if not sampled:
        raise ScenarioError(
            "sampling",
            "(a table)",
            "no [sampling] without a sampled axis (uniform, integers or choice)",
            where,
        )
    method = raw.get("method", "latin-hypercube")
    if method not in SAMPLING_METHODS:
        raise ScenarioError(
            "sampling.method", method, f"one of {', '.join(SAMPLING_METHODS)}", where
        )
    count = raw.get("count")
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= MAX_ROWS:
        raise ScenarioError("sampling.count", count, f"an integer 1..{MAX_ROWS}", where)
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2**63:
        raise ScenarioError("sampling.seed", seed, "an integer >= 0", where)
    return Sampling(method, count, seed)


def _criteria(
    table: Mapping[str, Any], axes: tuple[Axis, ...], where: str
) -> tuple[AnyCriterion, ...]:
    out: list[AnyCriterion] = []
    catalogue = any(a.kind == fault_axis.KIND for a in axes)
    for name, text in table.items():
        if not CRITERION_NAME_RE.fullmatch(name):
            raise ScenarioError(
                f"criteria.{name}", text, "a name of letters, digits and '_' (a column name)", where
            )
        if catalogue and name == fault_axis.CRITERION:
            raise ScenarioError(
                f"criteria.{name}", text, "another name: the catalogue axis brings this one", where
            )
        out.append(criteria.parse(name, text, where))
    if catalogue:
        out.append(fault_axis.Reaction())
    return tuple(out)


def _keep(table: Mapping[str, Any], where: str) -> Keep:
    _only(table, ("recordings", "figures", "limit"), "keep.", where)
    values: dict[str, Any] = {}
    for key in ("recordings", "figures"):
        value = table.get(key, "none")
        if value not in KEEP_WHEN:
            raise ScenarioError(f"keep.{key}", value, f"one of {', '.join(KEEP_WHEN)}", where)
        values[key] = value
    limit = table.get("limit", DEFAULT_KEEP_LIMIT)
    if not isinstance(limit, int) or isinstance(limit, bool) or limit < 0:
        raise ScenarioError("keep.limit", limit, "an integer >= 0", where)
    return Keep(values["recordings"], values["figures"], limit)


def _metric(value: object, key: str, where: str) -> str:
    problem = criteria.key_problem(value) if isinstance(value, str) and value else "not a key"
    if problem:
        raise ScenarioError(key, value, f"a summary key ({problem})", where)
    return str(value)


def _metrics(raw: object, where: str) -> tuple[str, ...]:
    if not isinstance(raw, list) or not raw:
        raise ScenarioError("report.metrics", raw, "a non-empty list of summary keys", where)
    return tuple(_metric(v, "report.metrics", where) for v in raw)


def _positive(table: Mapping[str, Any], key: str, where: str, above: float = 0.0) -> float | None:
    value = table.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > above:
        raise ScenarioError(f"expect.{key}", value, f"a number > {above:g}", where)
    return float(value)


def _expectations(raw: object, axes: tuple[Axis, ...], where: str) -> tuple[Expectation, ...]:
    if not isinstance(raw, list):
        raise ScenarioError("expect", raw, "[[expect]] tables (an array of tables)", where)
    numeric = {a.keys[0] for a in axes if a.numeric}
    out = []
    for n, e in enumerate(raw):
        at = f"{where}: expect {n + 1}"
        if not isinstance(e, dict):
            raise ScenarioError("expect", e, "a table with claim, metric, along, shape", at)
        _only(e, ("claim", "metric", "along", "where", "shape", "spread", "ratio", "factor"),
              "expect.", at)  # fmt: skip
        claim = e.get("claim")
        if not isinstance(claim, str) or not claim:
            raise ScenarioError("expect.claim", claim, "a sentence saying what is claimed", at)
        metric = _metric(e.get("metric"), "expect.metric", at)
        along = e.get("along")
        if along not in numeric:
            raise ScenarioError(
                "expect.along",
                along,
                f"a numeric axis key ({', '.join(sorted(numeric)) or 'none'})",
                at,
            )
        shape = e.get("shape")
        if shape not in SHAPES:
            raise ScenarioError("expect.shape", shape, f"one of {', '.join(SHAPES)}", at)
        where_text = e.get("where")
        cond = None if where_text is None else criteria.parse("where", where_text, at)
        spread, ratio = _positive(e, "spread", at), _positive(e, "ratio", at, above=1.0)
        factor = _positive(e, "factor", at, above=1.0)
        if shape == "flat" and spread is None and ratio is None:
            raise ScenarioError("expect.shape", shape, "flat with spread and/or ratio", at)
        if shape != "flat" and factor is None:
            raise ScenarioError("expect.factor", None, f"a number > 1 for shape = {shape!r}", at)
        out.append(Expectation(claim, metric, str(along), cond, str(shape), spread, ratio, factor))
    return tuple(out)
