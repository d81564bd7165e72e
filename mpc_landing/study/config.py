"""Study configs (TOML): cells of a seeded Monte-Carlo over scenario keys and controllers.

    [study]
    name = "wind-edge"
    seeds = 1000          # trials per cell
    seed_start = 0
    controllers = ["mpc", "lqr-k3"]
    camera = "model"      # or "render"
    [base]
    scenario = "s1_wind"  # experiments/NAME.toml or a path; the keys below override it
    camera_latency = 0.1
    [[sweep]]
    key = "gust_std"
    values = [0.0, 0.25, 0.5, 1.0]   # or: range = { start = 0.0, stop = 1.0, num = 5 }

Cells are the product of the sweeps (a grid) and the controllers; with ``mode = "random"`` and
``samples = K`` in ``[study]``, K points drawn uniformly from the sweeps' ranges (values lists:
one of them), seeded by ``sample_seed``, times the controllers.  Every error is a
:class:`StudyError` naming the key; every cell's scenario is built (and so validated, with
units and ranges) before anything runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path

from ..control.registry import CONTROLLERS
from ..world.scenario import Scenario, ScenarioError
from ..tomlfile import read_toml

CAMERAS = ("model", "render")
MAX_TRIALS = 10**6  # trials in one study (cells x seeds): a run's plan fits in memory
_STUDY_KEYS = {"name", "seeds", "seed_start", "controllers", "camera", "mode", "samples",
               "sample_seed", "description"}


class StudyError(ValueError):
    """A study config that cannot be run."""


@dataclass(frozen=True)
class Cell:
    index: int
    controller: str
    values: tuple[tuple[str, object], ...]  # the swept keys' values in this cell
    scenario: Scenario  # base + overrides + these values, validated


@dataclass(frozen=True)
class Trial:
    cell: int
    seed: int
    controller: str
    camera: str
    scenario: Scenario
    id: str  # hash of the resolved parameters, the seed and the code version


@dataclass(frozen=True)
class Study:
    name: str
    seeds: int
    seed_start: int
    controllers: tuple[str, ...]
    camera: str
    base: Scenario
    overrides: dict  # [base]'s keys, applied over the base (and over a swept scenario)
    sweeps: tuple[tuple[str, tuple], ...]  # (key, values)
    source: dict  # the parsed TOML, for the ledger's fingerprint
    mode: str = "grid"  # or "random"
    samples: int = 0  # random mode: points drawn
    sample_seed: int = 0
    ranges: tuple = ()  # random mode: (key, (start, stop)) of the range sweeps

    @property
    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.source, sort_keys=True, default=str)
                              .encode()).hexdigest()[:16]

    def _points(self) -> list[tuple]:
        if self.mode == "grid":
            return list(itertools.product(*[v for _, v in self.sweeps])) if self.sweeps \
                else [()]
        import numpy as np

        rng = np.random.default_rng(self.sample_seed)
        span = dict(self.ranges)
        pts = []
        for _ in range(self.samples):
            pts.append(tuple(float(rng.uniform(*span[k])) if k in span else
                             vals[int(rng.integers(len(vals)))] for k, vals in self.sweeps))
        return pts

    def cells(self) -> list[Cell]:
        """Controller-major: every point of the sweeps for the first controller, then the
        next (each point's scenario built once, each swept scenario file read once)."""
        keys = [k for k, _ in self.sweeps]
        files: dict[str, Scenario] = {}
        points = []
        for combo in self._points():
            values = tuple(zip(keys, combo))
            v = dict(values)
            try:
                sc = self.base
                if "scenario" in v:
                    name = v.pop("scenario")
                    if name not in files:
                        files[name] = replace(Scenario.load(name), **self.overrides)
                    sc = files[name]
                points.append((values, replace(sc, **v)))
            except ScenarioError as exc:
                raise StudyError(f"sweep {', '.join(f'{k} = {x}' for k, x in values)}: "
                                 f"{exc}") from None
        return [Cell(i, ctl, values, sc) for i, (ctl, (values, sc)) in
                enumerate(itertools.product(self.controllers, points))]

    def trials(self, code_version: str) -> list[Trial]:
        out = []
        for cell in self.cells():
            params = json.dumps({"scenario": cell.scenario.values(),
                                 "controller": cell.controller, "camera": self.camera},
                                sort_keys=True)
            for seed in range(self.seed_start, self.seed_start + self.seeds):
                h = hashlib.sha256(f"{params}|{seed}|{code_version}".encode()).hexdigest()
                out.append(Trial(cell.index, seed, cell.controller, self.camera,
                                 cell.scenario, h[:24]))
        return out


def _int(name: str, v, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise StudyError(f"{name}: must be an integer {lo} .. {hi}, got {v!r}")
    return v


def _sweep_values(i: int, sw) -> tuple[str, tuple]:
    where = f"sweep[{i}]"
    if not isinstance(sw, dict):
        raise StudyError(f"{where}: must be a table with key and values (or range)")
    unknown = set(sw) - {"key", "values", "range"}
    if unknown:
        raise StudyError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
    key = sw.get("key")
    if key == "scenario":  # scenario files: the base's overrides apply to each
        vals = sw.get("values")
        if set(sw) != {"key", "values"} or not isinstance(vals, list) or not vals or \
                not all(isinstance(v, str) for v in vals) or len(set(vals)) != len(vals):
            raise StudyError(f"{where}: key = \"scenario\" takes values = [names or paths]")
        for v in vals:
            try:
                Scenario.load(v)
            except ScenarioError as exc:
                raise StudyError(f"{where}.values: {exc}") from None
        return key, tuple(vals)
    scalar = {f.name for f in fields(Scenario) if f.type in ("float", float)}
    if key not in scalar:
        raise StudyError(f"{where}.key: must be a numeric scenario key (one of "
                         f"{', '.join(sorted(scalar))}), got {key!r}")
    if ("values" in sw) == ("range" in sw):
        raise StudyError(f"{where}: give either values or range")
    if "values" in sw:
        vals = sw["values"]
        if not isinstance(vals, list) or not vals:
            raise StudyError(f"{where}.values: must be a non-empty list of numbers")
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise StudyError(f"{where}.values: {v!r} is not a finite number")
        if len(set(vals)) != len(vals):
            raise StudyError(f"{where}.values: repeated values")
        return key, tuple(float(v) for v in vals)
    r = sw["range"]
    if not isinstance(r, dict) or set(r) != {"start", "stop", "num"}:
        raise StudyError(f"{where}.range: must be {{start, stop, num}}, got {r!r}")
    num = _int(f"{where}.range.num", r["num"], 1, 10_000)
    for k in ("start", "stop"):
        v = r[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StudyError(f"{where}.range.{k}: must be a finite number, got {v!r}")
    a, b = float(r["start"]), float(r["stop"])
    if num > 1 and a == b:
        raise StudyError(f"{where}.range: start = stop with num > 1")
    vals = tuple(a + (b - a) * j / (num - 1) for j in range(num)) if num > 1 else (a,)
    return key, vals


def parse(data: dict, origin: str = "study") -> Study:
    if not isinstance(data, dict):
        raise StudyError(f"{origin}: not a table")
    unknown = set(data) - {"study", "base", "sweep"}
    if unknown:
        raise StudyError(f"unknown section(s) {', '.join(sorted(unknown))} (study, base, "
                         f"sweep)")
    st = data.get("study")
    if not isinstance(st, dict):
        raise StudyError("[study]: missing (name, seeds, controllers)")
    bad = set(st) - _STUDY_KEYS
    if bad:
        raise StudyError(f"[study]: unknown key(s) {', '.join(sorted(bad))}")
    name = st.get("name")
    if not isinstance(name, str) or not name.strip():
        raise StudyError(f"study.name: must be a non-empty string, got {name!r}")
    if not name.isprintable():  # (it is printed to terminals and embedded in reports)
        raise StudyError(f"study.name: control characters in {name!r}")
    desc = st.get("description", "")
    if not isinstance(desc, str):
        raise StudyError(f"study.description: must be a string, got {desc!r}")
    seeds = _int("study.seeds", st.get("seeds"), 1, 10**6)
    seed_start = _int("study.seed_start", st.get("seed_start", 0), 0, 2**62)
    ctls = st.get("controllers")
    if not isinstance(ctls, list) or not ctls:
        raise StudyError("study.controllers: must be a non-empty list")
    for c in ctls:
        if c not in CONTROLLERS:
            raise StudyError(f"study.controllers: unknown {c!r} (one of "
                             f"{', '.join(CONTROLLERS)})")
    if len(set(ctls)) != len(ctls):
        raise StudyError("study.controllers: repeated controller")
    camera = st.get("camera", "model")
    if camera not in CAMERAS:
        raise StudyError(f"study.camera: one of {', '.join(CAMERAS)}, got {camera!r}")
    if not isinstance(data.get("base", {}), dict):
        raise StudyError(f"[base]: must be a table, got {type(data.get('base')).__name__}")
    base_t = dict(data.get("base", {}))
    scen = base_t.pop("scenario", "static")
    if not isinstance(scen, str):
        raise StudyError(f"base.scenario: must be a name or a path, got {scen!r}")
    try:
        base = Scenario.load(scen)
        names = {f.name for f in fields(Scenario)}
        unknown = set(base_t) - names
        if unknown:
            raise StudyError(f"base: unknown scenario key(s) {', '.join(sorted(unknown))}")
        base = replace(base, **base_t)
    except ScenarioError as exc:
        raise StudyError(f"base: {exc}") from None
    sweeps_t = data.get("sweep", [])
    if not isinstance(sweeps_t, list):
        raise StudyError("[[sweep]]: must be an array of tables")
    sweeps = tuple(_sweep_values(i, sw) for i, sw in enumerate(sweeps_t))
    points = math.prod(len(v) for _, v in sweeps)
    if st.get("mode", "grid") == "random" and isinstance(st.get("samples"), int):
        points = st["samples"]
    if points * len(ctls) * seeds > MAX_TRIALS:
        raise StudyError(f"{points * len(ctls) * seeds} trials ({points} points x "
                         f"{len(ctls)} controllers x {seeds} seeds): at most {MAX_TRIALS} in "
                         f"one study (split it)")
    keys = [k for k, _ in sweeps]
    if len(set(keys)) != len(keys):
        raise StudyError("sweep: a key swept twice")
    mode = st.get("mode", "grid")
    if mode not in ("grid", "random"):
        raise StudyError(f"study.mode: \"grid\" or \"random\", got {mode!r}")
    samples, sample_seed, ranges = 0, 0, ()
    if mode == "random":
        samples = _int("study.samples", st.get("samples"), 1, 10**5)
        sample_seed = _int("study.sample_seed", st.get("sample_seed", 0), 0, 2**62)
        if not sweeps:
            raise StudyError("study.mode = \"random\" needs at least one [[sweep]]")
        ranges = tuple((sw["key"], (float(sw["range"]["start"]), float(sw["range"]["stop"])))
                       for sw in sweeps_t if "range" in sw)
    elif "samples" in st or "sample_seed" in st:
        raise StudyError("study.samples, study.sample_seed: only with mode = \"random\"")
    study = Study(name, seeds, seed_start, tuple(ctls), camera, base, base_t, sweeps, data,
                  mode, samples, sample_seed, ranges)
    study.cells()  # every cell's scenario validated now, before any trial runs
    return study


def load(path: str | Path) -> Study:
    p = Path(path)
    if not p.is_file():
        raise StudyError(f"{p}: no such file")
    return parse(read_toml(p, StudyError), str(p))
