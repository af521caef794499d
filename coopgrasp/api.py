"""The Python API: what `coopgrasp run` does, for notebooks and scripts (docs/python-api.md).

    from coopgrasp import api

    exp = api.load("experiments/stable_grasp.yaml", {"duration_s": 10})
    result = api.run(exp, progress=True)
    result.status, result.metrics.forces[0].settling_time_s, result.log_path
    [(c.name, c.passed, c.figure) for c in result.claims]   # the `expect:` verdicts
    data = result.data()          # every per-tick signal as numpy arrays

The same functions as the CLI's: `load_experiment` (with its located errors), `build`, the
loop's `run`, `run_metrics`, `run_claims`, `read_log`; no subprocess. A config mistake raises
`ConfigError`, whose message is the CLI's `file:line:col: error: path: message` lines.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coopgrasp.analysis.claims import ClaimResult, failed
from coopgrasp.analysis.metrics import RunMetrics, rounded
from coopgrasp.analysis.summary import print_summary, run_claims, run_metrics
from coopgrasp.config.errors import ConfigError, Location, Problem
from coopgrasp.config.load import Loaded, load_experiment
from coopgrasp.core.records import EventRecord
from coopgrasp.pipeline.build import Runtime, build, default_log_path
from coopgrasp.pipeline.runner import RunResult
from coopgrasp.pipeline.runner import run as run_loop
from coopgrasp.recording.reader import LogData, read_log
from coopgrasp.registry import Registries

__all__ = ["ClaimResult", "ConfigError", "Experiment", "Result", "load", "read_log", "run"]

Overrides = Mapping[str, Any] | Sequence[str]


def _set_args(overrides: Overrides) -> list[str]:
    """`--set` strings from {"object.stiffness_n_per_m": 300} (values as JSON, which is YAML)
    or from ["object.stiffness_n_per_m=300"] as given."""
    if isinstance(overrides, Mapping):
        return [f"{k}={json.dumps(v)}" for k, v in overrides.items()]
    return [str(s) for s in overrides]


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file with its overrides, ready to run (any number of times)."""

    path: Path  # the experiment file
    overrides: tuple[str, ...]  # the `--set` strings applied, in order
    loaded: Loaded  # the validated model and where each value came from
    registries: Registries  # the component types it was validated against
    include_roots: tuple[Path, ...] = ()  # extra folders its includes may read below

    @property
    def config(self) -> Any:
        """The validated, frozen config model (`config.duration_s`, `config.robots[...]`)."""
        return self.loaded.model

    @property
    def name(self) -> str:
        """The experiment's name."""
        return str(self.loaded.model.name)

    def with_overrides(self, overrides: Overrides) -> Experiment:
        """The same file with more overrides applied after these (validated again)."""
        return load(
            self.path,
            [*self.overrides, *_set_args(overrides)],
            registries=self.registries,
            include_roots=self.include_roots,
        )


def load(
    path: str | Path,
    overrides: Overrides = (),
    *,
    registries: Registries | None = None,
    include_roots: Sequence[str | Path] = (),
) -> Experiment:
    """Load and validate an experiment file, with overrides as a mapping of dotted paths
    (`{"robots.serial.controller.gamma": 0.002, "events": []}`) or `--set` strings; raises
    ConfigError naming file:line:col of every mistake. Includes read files below the
    experiment's project and installed description packages, and below `include_roots`."""
    if registries is None:
        from coopgrasp.builtins import default_registries

        registries = default_registries()
    args = _set_args(overrides)
    _check_exists(Path(path))
    roots = tuple(Path(r) for r in include_roots)
    loaded = load_experiment(path, registries, args, include_roots=roots)
    return Experiment(Path(path), tuple(args), loaded, registries, roots)


def _check_exists(path: Path) -> None:
    """A relative path that is not there (a notebook runs in its own folder, not the
    repository's): say where it was looked for, and where the shipped experiments are."""
    if path.exists() or path.is_absolute():
        return
    shipped = Path(__file__).resolve().parents[1] / "experiments"
    hint = ""
    if (shipped / path.name).is_file():
        hint = f"; the shipped one is {shipped / path.name}"
    raise ConfigError(
        [
            Problem(
                Location(str(path), 1, 1),
                (),
                f"no such file (relative to the current folder {Path.cwd()}){hint}",
            )
        ]
    )


@dataclass
class Result:
    """What a run produced: its status, metrics, events and log, and its arrays (`data()`)."""

    status: str  # 'completed', 'safe_stop', 'interrupted' or 'failed'
    metrics: RunMetrics | None  # the numbers `coopgrasp run` prints (None: no tick ran)
    log_path: Path | None  # the MCAP log (None: not recorded)
    events: list[EventRecord]  # everything that happened, with times in s
    sim_s: float  # simulated (or, on hardware, real) seconds run
    wall_s: float  # wall-clock seconds the loop took
    error: str | None  # what failed or stopped the run, if anything
    runtime: Runtime = field(repr=False)  # the built run (history, supervisor, backend setup)
    raw: RunResult = field(repr=False)  # the loop's own result
    # the verdicts of the experiment's declared claims (`expect:`), in file order: name, passed
    # (None: not judged, the run ended before the time it is about), figure (in words), value
    claims: list[ClaimResult] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.raw.real_time_factor

    @property
    def unmet(self) -> list[ClaimResult]:
        """The declared claims the run does not meet (not-judged ones are not among them)."""
        return failed(self.claims)

    @property
    def ok(self) -> bool:
        """What exit code 0 of `coopgrasp run` means: the run completed, every robot touched the
        object, every judged claim is met and the simulation's truth check found nothing."""
        return (
            self.status == "completed"
            and self.metrics is not None
            and all(m.first_contact_s is not None for m in self.metrics.forces)
            and not self.unmet
            and not self.raw.truth_failures
        )

    def claims_dict(self) -> list[dict[str, Any]]:
        """The claims' verdicts as plain data (as claims.json of `coopgrasp report` has them)."""
        return [c.as_dict() for c in self.claims]

    def metrics_dict(self) -> dict[str, Any]:
        """The metrics as metrics.json has them: plain data, rounded to what each unit resolves."""
        if self.metrics is None:
            return {}
        return rounded(self.metrics.as_dict(), self.runtime.experiment.dt_s)

    def data(self) -> LogData | Any:
        """Every per-tick signal as arrays (t_s, force, force_ref, x, x_d, x_c, x_r, object,
        separation, ...; robot columns in `robot_names` order): read back from the log, or,
        for a run without one, the run's own History (the same field names)."""
        if self.log_path is not None:
            return read_log(self.log_path)
        return self.runtime.history

    def summary(self, width: int = 100) -> str:
        """The text `coopgrasp run` prints at the end."""
        import io

        from rich.console import Console

        buf = io.StringIO()
        # never Jupyter's display: in a notebook rich would show it in the cell, not return it
        console = Console(
            file=buf, width=width, color_system=None, force_jupyter=False, force_terminal=False
        )
        print_summary(console, self.runtime, self.raw, self.metrics, self.claims)
        return buf.getvalue()

    def _repr_html_(self) -> str:
        """A notebook cell's view of the result: the summary as preformatted text."""
        import html

        return f"<pre>{html.escape(self.summary())}</pre>"


#: seconds of wall time between two progress lines when the output is not a terminal
PLAIN_PROGRESS_PERIOD_S = 5.0


def plain_progress(
    line: Callable[[int, int, float], str],
    write: Callable[[str], object] | None = None,
    period_s: float = PLAIN_PROGRESS_PERIOD_S,
) -> Callable[[int, int], None]:
    """A progress callback for output that is not a terminal (a CI log, `| tee`, nohup): one
    line, `line(done, total, wall_s)`, every `period_s` of wall time and one at the end, where a
    progress bar would draw nothing. `write` defaults to stderr."""
    import sys

    out = write if write is not None else (lambda text: print(text, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    state = {"next": t0 + period_s, "ended": False}

    def progress(done: int, total: int) -> None:
        now = time.perf_counter()
        end = done >= total
        if (now >= state["next"] and not end) or (end and not state["ended"]):
            state["next"] = now + period_s
            state["ended"] = end
            out(line(done, total, now - t0))

    return progress


def _run_line(exp: Any) -> Callable[[int, int, float], str]:
    """'stable_grasp: 12.0 / 40.0 s simulated (30 %), 9.8x real time'"""

    def line(done: int, total: int, wall_s: float) -> str:
        sim = done * exp.dt_s
        rtf = f", {sim / wall_s:.1f}x real time" if wall_s > 0 else ""
        return (
            f"{exp.name}: {sim:.1f} / {exp.duration_s:.1f} s simulated "
            f"({100.0 * done / max(total, 1):.0f} %){rtf}"
        )

    return line


def _has_ipywidgets() -> bool:
    import importlib.util

    return importlib.util.find_spec("ipywidgets") is not None


@contextlib.contextmanager
def progress_bar(exp: Any, console: Any = None) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar for a simulated run (the CLI's): yields the loop's progress callback.
    Where the console is not a terminal, a plain line every few seconds instead."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    console = console if console is not None else Console(stderr=True)
    if console.is_jupyter and not _has_ipywidgets():  # rich's bar needs them in a notebook
        yield plain_progress(_run_line(exp), print)  # lines in the cell's output
        return
    if not console.is_terminal and not console.is_jupyter:
        yield plain_progress(_run_line(exp))
        return
    with Progress(
        TextColumn(f"[bold]{exp.name}[/]"),
        BarColumn(),
        TextColumn("{task.fields[sim]:>7.2f} / {task.fields[total_s]:.1f} s sim"),
        TextColumn("{task.fields[rtf]:>6.1f}x real time"),
        TimeRemainingColumn(),
        console=console,
        transient=True,
    ) as bar:
        task = bar.add_task("run", total=exp.n_ticks, sim=0.0, total_s=exp.duration_s, rtf=0.0)
        t0 = time.perf_counter()

        def progress(done: int, total: int) -> None:
            spent = max(time.perf_counter() - t0, 1e-9)
            bar.update(task, completed=done, sim=done * exp.dt_s, rtf=done * exp.dt_s / spent)

        yield progress


def run(
    experiment: Experiment | str | Path,
    overrides: Overrides = (),
    *,
    log: str | Path | bool = True,
    progress: bool | Callable[[int, int], None] = False,
) -> Result:
    """Build and run an experiment (an `Experiment`, or a file path loaded with `overrides`).

    `log`: True writes logs/<name>-<UTC>.mcap (if the experiment records at all), a path writes
    there, False writes none. `progress`: True draws the CLI's progress bar, a callable is
    called as progress(ticks_done, ticks_total) about every 0.1 s of wall time. A fault or a
    safety stop is a status in the result, not an exception (as in the CLI)."""
    exp = experiment if isinstance(experiment, Experiment) else load(experiment, overrides)
    if isinstance(experiment, Experiment) and overrides:
        exp = experiment.with_overrides(overrides)
    runtime = build(exp.loaded, exp.registries)
    cfg = runtime.experiment
    log_path: Path | None = None
    if log is not False and cfg.recording.enabled:
        log_path = default_log_path(cfg.name) if log is True else Path(log)
    if progress is True and not runtime.clock.wall:
        with progress_bar(cfg) as callback:
            raw = run_loop(runtime, log_path=log_path, progress=callback)
    else:
        callback = progress if callable(progress) else None
        raw = run_loop(runtime, log_path=log_path, progress=callback)
    metrics = run_metrics(runtime, raw)
    return Result(
        status=raw.status,
        metrics=metrics,
        log_path=raw.log_path,
        events=list(raw.events),
        sim_s=raw.sim_s,
        wall_s=raw.wall_s,
        error=raw.error,
        runtime=runtime,
        raw=raw,
        claims=run_claims(runtime, raw) if metrics is not None else [],
    )
