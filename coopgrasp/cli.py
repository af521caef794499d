"""The `coopgrasp` command. Heavy modules are imported inside commands so `--help` is instant.

Exit codes: 0 success, 1 a run that failed, 2 a usage or config error, 130 interrupted by
SIGINT, 143 by SIGTERM.

Signals, at any moment of the process's life: the handlers are installed here, before anything
heavy is imported. While the program starts (its imports) a signal ends it at once (nothing is
running yet); once a command runs, SIGINT and SIGTERM raise `Signalled` (a KeyboardInterrupt),
which the run turns into a clean stop, and a second one too (the run then stops waiting for
its log); a third, or a signal whose exception something swallowed, never leaves the process
unkillable: a third ends it at once. Once the command is over and its exit code decided, a
signal no longer changes it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from pathlib import Path

from coopgrasp.core.errors import Signalled  # (core imports nothing heavy)

#: the SIGINTs and SIGTERMs received, in order; the first decides the exit code (128 + it)
_RECEIVED: list[int] = []
#: "start" while the program imports, "work" while a command runs, "exit" once it is decided;
#: the exit code then, and whether "interrupted" was said
_STATE: dict = {"phase": "start", "code": 0, "said": False}


def _on_signal(signum: int, frame: object) -> None:
    _RECEIVED.append(signum)
    if _STATE["phase"] == "exit":  # the command is over: its exit code stands
        os._exit(_STATE["code"])
    if _STATE["phase"] == "work" and len(_RECEIVED) < 3:  # a command cleans up
        raise Signalled(signum)
    # importing (nothing to clean up), or a third signal: end now, as asked
    with contextlib.suppress(OSError):
        os.write(2, f"interrupted (signal {_RECEIVED[0]})\n".encode())
    os._exit(128 + _RECEIVED[0])


def _install_handlers() -> None:
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)


if __name__ == "__main__" or Path(sys.argv[0]).name == "coopgrasp":  # the program, not an import
    _install_handlers()

from collections.abc import Callable  # noqa: E402 - after the handlers
from typing import TYPE_CHECKING, Annotated, Any  # noqa: E402

import typer  # noqa: E402

if TYPE_CHECKING:
    from coopgrasp.registry import Registries

app = typer.Typer(
    name="coopgrasp",
    help="Declarative experiments for cooperative robot grasping with optimal admittance control.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

EXIT_FAILED = 1
EXIT_CONFIG = 2
EXIT_INTERRUPTED = 130

BIND_OPTION = typer.Option(
    "--bind",
    help="Address the servers started here listen on (--web's two ports, the viewer's); "
    "0.0.0.0: every interface.",
)
BACKEND_OPTION = typer.Option(
    "--backend",
    help="Run on this backend with its defaults (e.g. mujoco, pybullet) instead of the file's.",
)

INCLUDE_ROOT_OPTION = typer.Option(
    "--include-root",
    help="Also let includes (!include, spec:) read files below DIR (repeatable); by default "
    "only the experiment's project and installed description packages.",
)

log_app = typer.Typer(help="Look into and repair MCAP logs.", no_args_is_help=True)
app.add_typer(log_app, name="log")
robot_app = typer.Typer(help="Look at robot files: their joints and a picture, their reach.")
app.add_typer(robot_app, name="robot")


def _print_version(value: bool) -> None:
    if value:
        from coopgrasp import __version__

        typer.echo(f"coopgrasp {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Declarative experiments for cooperative robot grasping with optimal admittance control."""


def _catch_signals() -> None:
    """Turn SIGINT and SIGTERM into a clean stop of the loop (a second one stops its waits; the
    handlers are never set to ignore: see the module's docstring)."""
    _STATE["phase"] = "work"
    _install_handlers()


def _interrupted_before_the_run(exc: Any) -> typer.Exit:
    """SIGINT or SIGTERM (a Signalled) while the run is loaded or built: say so; exit code."""
    signum = _RECEIVED[0] if _RECEIVED else exc.signum
    _err(f"interrupted (signal {signum}) before the run started: nothing was run or logged")
    return typer.Exit(128 + signum)


def _before_the_run(step: Callable[[], Any]) -> Any:
    """Load or build a run: a signal meanwhile is an interrupted run, whatever exception it
    became (e.g. MuJoCo's init interrupted: "initialization failed"); a config mistake is its
    located lines and exit 2."""
    from coopgrasp.config.errors import ConfigError

    try:
        return step()
    except Signalled as exc:
        raise _interrupted_before_the_run(exc) from None
    except Exception as exc:
        if (sig := _signalled()) is not None:
            raise _interrupted_before_the_run(sig) from None
        if not isinstance(exc, ConfigError):
            raise
        _err(str(exc))
        raise typer.Exit(EXIT_CONFIG) from None


def _signalled() -> Signalled | None:
    """The signal behind an error, if one came (a compiled module's init may turn the
    Signalled it was interrupted by into an ImportError, and a loader into a config error)."""
    return Signalled(_RECEIVED[0]) if _RECEIVED else None


def _err(text: str) -> None:
    if text.startswith("interrupted"):
        _STATE["said"] = True
    typer.echo(text, err=True)


def _check_log_arg(log: Path) -> None:
    """An input log must be an MCAP file: one-line errors and exit 2 otherwise."""
    from coopgrasp.recording.scan import is_mcap

    if not log.exists():
        _err(f"error: no such log: {log}")
        raise typer.Exit(EXIT_CONFIG)
    if not log.is_file():
        _err(f"error: {log} is not a file (give an MCAP log)")
        raise typer.Exit(EXIT_CONFIG)
    if not is_mcap(log):
        _err(f"error: {log}: not an MCAP log")
        raise typer.Exit(EXIT_CONFIG)


def _write_failed(what: object, exc: OSError) -> typer.Exit:
    """A one-line error for an output that cannot be written: exit 1 when the disk is full
    (the machine's fault), 2 when the path itself is wrong (the user's)."""
    import errno

    full = exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO)
    name = str(exc.filename).removesuffix(".partial") if exc.filename else what
    _err(f"error: cannot write {name}: {exc.strerror or exc}")
    return typer.Exit(EXIT_FAILED if full else EXIT_CONFIG)


def _registries() -> Registries:
    """Built-ins plus entry-point plugins; a broken plugin stops the command loudly."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.registry import PluginError, RegistryError

    try:
        return default_registries()
    except (PluginError, RegistryError) as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None


def _wall_progress(exp: Any) -> Any:
    """A one-line status for wall-clock runs, drawn once a second by the loop between ticks
    (a rich progress bar costs milliseconds a draw, and its thread takes the GIL at random).
    Where stderr is not a terminal, a plain line every few seconds instead."""
    if not sys.stderr.isatty():
        from coopgrasp.api import plain_progress

        return plain_progress(
            lambda done, total, wall_s: (
                f"{exp.name}: {done * exp.dt_s:.1f} / {exp.duration_s:.1f} s on the wall clock"
            )
        )

    def progress(done: int, total: int) -> None:
        sys.stderr.write(
            f"\r{exp.name}: {done * exp.dt_s:7.1f} / {exp.duration_s:.1f} s on the wall clock"
        )
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return progress


def _log_state(result: Any) -> str:
    """What the run left on disk, said as it is."""
    if result.log_note:
        return result.log_note
    if result.log_path is None:
        return "no log was written"
    if result.log_finalized:
        return "the log is finalised"
    return f"the log {result.log_path} is not finalised (coopgrasp log recover reads it)"


def _true_contact_note(runtime: Any, robots: list[str], digest: Any) -> str:
    """In simulation: the true force of robots that measured no contact (a stuck sensor)."""
    import numpy as np

    h = runtime.history
    names = [ch.name for ch in runtime.channels]
    notes = []
    for name in robots:
        i = names.index(name)
        if digest is not None:  # a ring History: the digest followed the whole run
            peak = digest.true_peak(i)
        else:
            true = h.force_true[: h.count, i]
            peak = float(np.max(true)) if true.size and np.all(np.isfinite(true)) else 0.0
        if peak > 0.1:
            notes.append(f"{name}'s true contact force reached {peak:.3g} N")
    if not notes:
        return ""
    return ": in this simulation " + ", ".join(notes) + ", so its sensor reads nothing"


@app.command()
def run(
    experiment: Annotated[Path, typer.Argument(help="Experiment YAML file.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Log file (default logs/<name>-<UTC>.mcap).")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a config value: path.to.key=value (repeatable)."),
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Override duration_s (seconds).")
    ] = None,
    no_log: Annotated[bool, typer.Option("--no-log", help="Do not write a log.")] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Overwrite an existing log given with --out.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of failures.")] = False,
    no_native: Annotated[
        bool, typer.Option("--no-native", help="Run the Python control path (not the compiled).")
    ] = False,
    backend: Annotated[str | None, BACKEND_OPTION] = None,
    view: Annotated[
        bool,
        typer.Option(
            "--view", help="Watch the run live: the Rerun viewer here (or --web, --connect)."
        ),
    ] = False,
    web: Annotated[
        bool,
        typer.Option(
            "--web", help="Watch it live in Rerun's web viewer served from here; prints its URL."
        ),
    ] = False,
    connect: Annotated[
        str | None,
        typer.Option(
            "--connect", help="Stream it live to a viewer at rerun+http://HOST:PORT/proxy."
        ),
    ] = None,
    web_port: Annotated[int, typer.Option("--web-port", help="HTTP port of --web.")] = 9090,
    grpc_port: Annotated[
        int, typer.Option("--grpc-port", help="gRPC port of --web, or of the --view viewer.")
    ] = 9876,
    include_root: Annotated[list[Path] | None, INCLUDE_ROOT_OPTION] = None,
    bind: Annotated[str, BIND_OPTION] = "127.0.0.1",
) -> None:
    """Run an experiment and write its MCAP log (--view, --web, --connect: watch it live)."""
    import math

    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build, default_log_path

    _catch_signals()  # from here a SIGTERM is a clean stop too, while the run is built as well
    sink = _live_sink(view, web, connect, web_port, grpc_port, bind)
    registries = _registries()
    overrides: list[str | tuple[str, str]] = list(set_ or [])
    if duration is not None:  # its errors name --duration, not a --set never typed
        value = (
            repr(duration)
            if math.isfinite(duration)
            else ".nan"
            if duration != duration
            else (".inf" if duration > 0 else "-.inf")
        )
        overrides.append(("<--duration>", f"duration_s={value}"))
    loaded = _before_the_run(
        lambda: load_experiment(
            experiment, registries, overrides, backend, include_roots=include_root or ()
        )
    )
    # the live view's process and servers start while the run is built: its URL at once
    where = (web_port, grpc_port, bind)
    live = _open_live(sink, loaded.model.name, connect, where) if sink else None
    runtime = None
    try:
        # a ring History: memory does not grow with the run (the log holds it, the digest
        # computes the summary's numbers as the ticks go by)
        runtime = _before_the_run(
            lambda: build(loaded, registries, native=not no_native, ring=True)
        )
        exp = runtime.experiment
        log_path = None
        if exp.recording.enabled and not no_log:
            try:
                log_path = _claim_log(out, force, exp, default_log_path)
            except BaseException:
                runtime.backend.close()
                raise
        if live is not None:
            _start_live(live, runtime, log_path)
        for name, why in runtime.python_path_why.items():
            _err(
                f"note: {name} runs the Python control path ({why}), several times slower "
                "than the compiled one (docs/native.md says what it covers)"
            )
        result, metrics, claims, digest = _run_watched(runtime, log_path, quiet, live, web)
    finally:
        if live is not None:  # an error or a signal before the end: the view must not outlive
            live.close(timeout_s=5.0)
            if runtime is not None:
                runtime.history.release()
    unconfirmed = [e for e in result.events if e.name == "motors.unconfirmed"]
    for e in unconfirmed:  # a stop that could not be confirmed: said whatever else happened
        _err(f"error: {e.values['message']}")
    for failure in result.truth_failures:  # simulation truth: the supervisor let it through
        _err(f"error: truth.force_limit at {failure}")
    if result.status == "completed" and metrics is not None:
        never = [m.robot for m in metrics.forces if m.first_contact_s is None]
        if never:
            other = sorted(
                {
                    f"{e.values['robot']}'s {e.values['link']}"
                    for e in result.events
                    if e.name == "contact.unsensed" and e.values.get("robot") in never
                }
            )
            also = f"; {', '.join(other)} did touch it, unsensed" if other else ""
            _err(
                f"error: {', '.join(never)} never touched the object: the admittance law needs a "
                "first contact (check the object's position, the trajectories' pinch and the "
                "tool; a force sensor stuck at zero from the start reads the same as no contact, "
                f"and cannot be told from it by measurement){also}"
                + _true_contact_note(runtime, never, digest)
            )
            raise typer.Exit(EXIT_FAILED)
    unmet = [c for c in claims if c.passed is False]
    if result.status == "completed" and unmet:
        _err(
            "error: the run does not meet its claims (expect:): "
            + "; ".join(f"{c.name} ({c.figure})" for c in unmet)
        )
        raise typer.Exit(EXIT_FAILED)
    if result.truth_failures and result.status != "interrupted":
        raise typer.Exit(EXIT_FAILED)
    if result.status == "interrupted":
        signum = result.signal or 2
        _err(f"interrupted (signal {signum}) at t = {result.sim_s:.3f} s; {_log_state(result)}")
        raise typer.Exit(128 + signum)
    if result.status == "safe_stop":
        at = runtime.supervisor.stopped_at
        _err(f"safe stop at t = {at:.3f} s: {result.error}; {_log_state(result)}")
        raise typer.Exit(EXIT_FAILED)
    if result.status == "failed":
        _err(f"error: run failed at t = {result.sim_s:.3f} s: {result.error}")
        if debug and result.exception is not None:
            import traceback

            traceback.print_exception(result.exception)
        raise typer.Exit(EXIT_FAILED)
    if unconfirmed:  # a completed run whose motors may still be on has not ended well
        raise typer.Exit(EXIT_FAILED)


def _run_watched(
    runtime: Any, log_path: Path | None, quiet: bool, live: Any, web: bool
) -> tuple[Any, Any, list[Any], Any]:
    """Run the loop (progress bar, live view), print the summary; (result, metrics, claims,
    digest: a ring History's numbers, or None)."""
    from rich.console import Console

    from coopgrasp.analysis.summary import digest_for, print_summary, run_claims, run_metrics
    from coopgrasp.api import progress_bar
    from coopgrasp.pipeline.runner import run as run_loop

    exp = runtime.experiment
    if log_path is not None:
        from coopgrasp.recording.writer import leftover_partials

        for left in leftover_partials(log_path.parent):
            _err(
                f"warning: {left} was left by a run that died before its first flush (no tick "
                "of it was written): delete it"
            )

    console = Console(stderr=True)
    wall = runtime.clock.wall  # real time: the loop must not share its ticks with a drawing

    result = None
    digest = digest_for(runtime)
    rows = digest.rows if digest is not None else None
    try:
        if quiet:
            result = run_loop(runtime, log_path=log_path, rows=rows)
        elif wall:
            result = run_loop(
                runtime,
                log_path=log_path,
                progress=_wall_progress(exp),
                progress_period_s=1.0,
                rows=rows,
            )
        else:
            with progress_bar(exp, console) as progress:
                result = run_loop(runtime, log_path=log_path, progress=progress, rows=rows)
    finally:
        problem = None
        if live is not None:  # the rest of the run to the live view, even if the run raised
            problem = live.stop(runtime.history.count, result.events if result else [])
    metrics = run_metrics(runtime, result, digest)
    claims = run_claims(runtime, result, digest) if metrics is not None else []
    print_summary(console, runtime, result, metrics, claims, digest)
    if live is not None:  # after Ctrl-C of the run the serving ends with it
        _finish_live(live, problem, web and result.status != "interrupted")
    return result, metrics, claims, digest


def _claim_log(out: Path | None, force: bool, exp: Any, default_log_path: Any) -> Path:
    """The run's log path: a fresh default name (never shared with another run) or `out`,
    which must not be a folder nor an existing log (unless `force`); the disk must have room
    for the log estimated from the experiment. One-line errors."""
    from coopgrasp.recording.space import estimated_log_bytes, free_bytes
    from coopgrasp.recording.writer import (
        LogClaimed,
        not_a_file,
        partial_path,
        release_at_exit,
        reserve_log,
    )

    try:
        if out is not None:
            what = not_a_file(out)
            if what == "a folder":
                _err(f"error: --out {out} is a folder; give a file name such as {out / 'run.mcap'}")
                raise typer.Exit(EXIT_CONFIG)
            if what is not None:  # a FIFO, a device: a log is a file (and a FIFO would block)
                _err(f"error: --out {out} is {what}, not a regular file; give a file name")
                raise typer.Exit(EXIT_CONFIG)
            reserve_log(out, force=force)  # atomically, before the run: one run per name
            path = out
        else:
            path = default_log_path(exp.name)
            release_at_exit(path)
    except LogClaimed as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    except OSError as exc:  # an unwritable folder: the same line and code with or without -o
        raise _write_failed("the log folder", exc) from None
    need, free = estimated_log_bytes(exp), free_bytes(path)
    if free is not None and free < need:
        partial_path(path).unlink(missing_ok=True)  # the empty name claimed above
        _err(
            f"error: the log needs about {need / 1e6:.1f} MB ({exp.duration_s:g} s at "
            f"{exp.rate_hz:g} Hz, {len(exp.robots)} robots) but {path.parent} has "
            f"{free / 1e6:.1f} MB free; free some space, --out elsewhere or --no-log"
        )
        raise typer.Exit(EXIT_FAILED)
    return path


def _live_sink(
    view: bool, web: bool, connect: str | None, web_port: int, grpc_port: int, bind: str
) -> str | None:
    """Where the live view goes ('view', 'web', 'connect', None: no live view): --web and
    --connect say where (with or without --view), --view alone is the native viewer here.
    What cannot work is said before anything is built (exit 2)."""
    if not (view or web or connect is not None):
        return None
    from coopgrasp.replay import viewer

    if web and connect is not None:
        _err("error: give one of --web, --connect, not both")
        raise typer.Exit(EXIT_CONFIG)
    try:
        bind = viewer.bind_address(bind)
        if connect is not None:
            url, host, port = viewer.proxy_url(connect)
            if not viewer.listening(host, port, 2.0):
                raise viewer.ViewerError(
                    f"nothing listens at {url}: start a viewer there first (`rerun`)"
                )
            return "connect"
        if web:
            viewer.check_ports(bind, web_port, grpc_port)
            return "web"
    except viewer.ViewerError as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    if not view:
        return None
    why = viewer.no_display()
    if why is not None:
        _err(
            f"error: --view cannot open a window here: {why}; watch it with --web (served "
            "from this machine) or --connect URL (a viewer elsewhere), or replay the log later"
        )
        raise typer.Exit(EXIT_CONFIG)
    return "view"


def _open_live(sink: str, name: str, connect: str | None, where: tuple[int, int, str]) -> Any:
    """Start the live-view process and its sink (servers on `where`: web port, gRPC port and
    bind address; viewer) and say where to watch."""
    from coopgrasp.replay.live import LiveError, LiveSink, LiveView
    from coopgrasp.replay.viewer import ViewerError, bind_address, quiet_sdk_logs, reach_hint

    quiet_sdk_logs()
    web_port, grpc_port, bind = where[0], where[1], bind_address(where[2])
    try:
        live = LiveView(LiveSink(sink, name, connect, web_port, grpc_port, bind))
    except (LiveError, ViewerError, OSError) as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    if live.info.page_url:
        typer.echo(f"live view: open {live.info.page_url}", err=True)
        typer.echo(f"  ({reach_hint(bind, web_port, grpc_port)})", err=True)
    else:
        typer.echo(f"live view: streaming to {live.info.where}", err=True)
    return live


def _start_live(live: Any, runtime: Any, log_path: Path | None) -> None:
    """Hand the live view the built run and its shared History (before the loop)."""
    from coopgrasp.replay.live import LiveError, setup_for, share_history

    try:
        share_history(runtime)
        live.start(setup_for(runtime, log_path), runtime.history)
    except (LiveError, OSError) as exc:
        runtime.history.release()
        runtime.backend.close()
        if log_path is not None and log_path.is_file() and log_path.stat().st_size == 0:
            log_path.unlink()  # the empty default name claimed for the log
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    except BaseException:  # Ctrl-C while it maps the run
        runtime.history.release()
        runtime.backend.close()
        raise


def _finish_live(live: Any, problem: str | None, serve: bool) -> None:
    """End the live view; a web view (`serve`) keeps being served until Ctrl-C."""
    if problem is not None:
        _err(f"warning: {problem}")
    if serve and problem is None:
        import signal

        _err(f"the run is over; still serving {live.info.page_url} (Ctrl-C stops)")

        def stop_serving(signum: int, frame: object) -> None:
            raise KeyboardInterrupt

        # the run's handlers ignore a second signal; here one ends the serving
        signal.signal(signal.SIGINT, stop_serving)
        signal.signal(signal.SIGTERM, stop_serving)
        with contextlib.suppress(KeyboardInterrupt):
            live.wait()
    live.close()


@app.command()
def validate(
    files: Annotated[list[Path], typer.Argument(help="Experiment or robot YAML files.")],
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="Override: path.to.key=value (repeatable).")
    ] = None,
    backend: Annotated[str | None, BACKEND_OPTION] = None,
    include_root: Annotated[list[Path] | None, INCLUDE_ROOT_OPTION] = None,
) -> None:
    """Check YAML files; print file:line:col: error: path: message for every problem."""
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_any
    from coopgrasp.config.schema import ExperimentBase, RobotSpec
    from coopgrasp.config.sweep import SweepConfig
    from coopgrasp.core.errors import BuildError
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.checks import validate_warnings
    from coopgrasp.pipeline.robot_checks import robot_findings

    registries = _registries()
    failed = False
    for f in files:
        try:
            loaded = load_any(
                f, registries, list(set_ or []), backend, include_roots=include_root or ()
            )
            if isinstance(loaded.model, ExperimentBase):
                runtime = build(loaded, registries, connect=False, ring=True)
                try:  # what `robot check` checks: reach along the path, singularity, start
                    problems, warnings = robot_findings(loaded, runtime)
                finally:
                    runtime.backend.close()
                for warning in warnings + validate_warnings(loaded):
                    _err(warning)
                if problems:
                    raise ConfigError(problems)
            if isinstance(loaded.model, RobotSpec):  # a robot.yaml: its URDF is checked too
                from coopgrasp.robots.model import load_robot_model

                try:
                    load_robot_model(loaded.model)
                except BuildError as exc:
                    raise ConfigError([loaded.problem(exc.path, exc.message)]) from None
            if isinstance(loaded.model, SweepConfig):  # a sweep: every point must validate too
                from coopgrasp.analysis.sweep import expand, point_warnings, validate_points

                try:
                    points = expand(loaded.model, backend)
                except ValueError as exc:  # too many points, zip axes of unequal length
                    raise ConfigError([loaded.problem(("axes",), str(exc))]) from None
                problems = validate_points(loaded.model, points, registries)
                if problems:
                    _err("\n".join(problems))
                    failed = True
                    continue
                for warning in point_warnings(loaded.model, points, registries):
                    _err(warning)
                # each point is built, not robot-checked (that is a run's worth of IK a point)
                typer.echo(
                    f"{f}: ok ({len(points)} points built; reach along the paths and start "
                    "poses not checked per point: `coopgrasp robot check` one)"
                )
                continue
        except ConfigError as exc:
            _err(str(exc))
            failed = True
            continue
        typer.echo(f"{f}: ok")
    if failed:
        raise typer.Exit(EXIT_CONFIG)


@robot_app.command("info")
def robot_info(
    file: Annotated[Path, typer.Argument(help="A robot.yaml.")],
    image: Annotated[
        Path | None, typer.Option("--image", help="Render the robot at home into this PNG.")
    ] = None,
) -> None:
    """Joints, limits, the tool, links and masses of a robot file (and a picture)."""
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_robot_spec
    from coopgrasp.core.errors import BuildError
    from coopgrasp.robots.model import load_robot_model

    try:
        loaded = load_robot_spec(file)
        try:
            model = load_robot_model(loaded.model)
        except BuildError as exc:
            raise ConfigError([loaded.problem(exc.path, exc.message)]) from None
    except ConfigError as exc:
        _err(str(exc))
        raise typer.Exit(EXIT_CONFIG) from None
    from coopgrasp.analysis.robot_report import render_robot, robot_info

    typer.echo("\n".join(robot_info(model)))
    if image is not None:
        typer.echo(f"image: {render_robot(model, image)}")


@robot_app.command("check")
def robot_check(
    file: Annotated[Path, typer.Argument(help="An experiment YAML.")],
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="Override: path.to.key=value (repeatable).")
    ] = None,
) -> None:
    """Per robot: is every point of its path reachable within the joint limits, how close it
    comes to a limit and to a singularity, and whether its start pose is clear of the floor,
    the object, the other robots and its own links."""
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build

    registries = _registries()
    try:
        loaded = load_experiment(file, registries, list(set_ or []))
        runtime = build(loaded, registries, connect=False)
    except ConfigError as exc:
        _err(str(exc))
        raise typer.Exit(EXIT_CONFIG) from None
    from coopgrasp.analysis.robot_report import check_reach

    try:
        reports = check_reach(runtime)
    finally:
        runtime.backend.close()
    for r in reports:
        typer.echo("\n".join(r.lines()))
    if not all(r.ok for r in reports):
        raise typer.Exit(EXIT_FAILED)


@app.command()
def report(
    log: Annotated[Path, typer.Argument(help="An MCAP log written by coopgrasp run.")],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output folder (default: <log>-report/, or the sweep's folder)."
        ),
    ] = None,
) -> None:
    """Metrics (metrics.json) and the paper's figures (PDF, PNG) from a log, or a sweep's maps."""
    if log.is_dir() and (log / "summary.csv").is_file():
        from coopgrasp.analysis.sweep_report import sweep_report

        paths, region = sweep_report(log, out=out)
        maps = len([p for p in paths if p.suffix == ".png"])
        typer.echo(f"{out or log}: {maps} maps (PDF and PNG) and report.md; {region}")
        return
    if log.is_dir():
        _err(f"error: {log} is a folder without summary.csv: give a log, or a sweep's folder")
        raise typer.Exit(EXIT_CONFIG)
    _check_log_arg(log)
    folder = out if out is not None else log.with_name(log.stem + "-report")
    if folder.exists() and not folder.is_dir():
        _err(f"error: --out {folder} is a file; give a folder for the report")
        raise typer.Exit(EXIT_CONFIG)
    import warnings

    from rich.console import Console

    from coopgrasp.analysis.contacts import cone_usage
    from coopgrasp.analysis.report import friction_of, write_report
    from coopgrasp.analysis.summary import print_claims, print_cone_usage, print_metrics
    from coopgrasp.recording.reader import read_log
    from coopgrasp.recording.scan import DecompressionBombError

    console = Console()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            data = read_log(log)
        except DecompressionBombError as exc:
            _err(f"error: {exc}")
            raise typer.Exit(EXIT_CONFIG) from None
        except Exception as exc:  # a damaged log is a one-line error, never a traceback
            _err(f"error: {log}: cannot be read ({type(exc).__name__}: {exc})")
            raise typer.Exit(EXIT_CONFIG) from None
    for w in caught:
        _err(f"warning: {w.message}")
    if data.count == 0:
        _err(f"error: {log} holds no controller samples")
        raise typer.Exit(EXIT_FAILED)
    try:
        metrics, paths, claims = write_report(data, folder)
    except OSError as exc:
        raise _write_failed(folder, exc) from None
    except Exception as exc:  # what a damaged log holds must not end in a traceback
        _err(f"error: {log}: no report from what it holds ({type(exc).__name__}: {exc})")
        raise typer.Exit(EXIT_CONFIG) from None
    print_metrics(console, metrics)
    print_cone_usage(console, cone_usage(data, data.events, friction_of(data)))
    print_claims(console, claims)
    figs = len([p for p in paths if p.suffix == ".png"])
    console.print(f"report: {folder / 'metrics.json'} and {figs} figures (PDF and PNG) in {folder}")
    unmet = [c for c in claims if c.passed is False]
    if unmet:
        _err(
            "error: the logged run does not meet its claims (expect:): "
            + "; ".join(f"{c.name} ({c.figure})" for c in unmet)
        )
        raise typer.Exit(EXIT_FAILED)


REPLAY_CHOICES = """show the log another way: coopgrasp replay {log} with one of
  --web                  serve Rerun's web viewer from this machine and print its URL (from
                         elsewhere: ssh -L 9090:127.0.0.1:9090 -L 9876:127.0.0.1:9876 HOST;
                         --bind 0.0.0.0 listens on every interface)
  --save FILE.rrd        write a recording; open it where there is a display: rerun FILE.rrd
  --connect URL          send it to a viewer running elsewhere (rerun+http://HOST:9876/proxy)
  --screenshot FILE.png  a picture of the viewer, drawn off-screen (--at T: at T seconds)"""


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        _err(f"error: --size must be WIDTHxHEIGHT in pixels, e.g. 1600x900, not {text!r}")
        raise typer.Exit(EXIT_CONFIG) from None
    return w, h


@app.command()
def replay(
    log: Annotated[Path, typer.Argument(help="An MCAP log written by coopgrasp run.")],
    save: Annotated[
        Path | None,
        typer.Option("--save", help="Write an .rrd file instead of opening the viewer."),
    ] = None,
    connect: Annotated[
        str | None,
        typer.Option(
            "--connect", help="Send to a viewer running elsewhere: rerun+http://HOST:PORT/proxy."
        ),
    ] = None,
    web: Annotated[
        bool,
        typer.Option("--web", help="Serve Rerun's web viewer from this machine; print its URL."),
    ] = False,
    web_port: Annotated[int, typer.Option("--web-port", help="HTTP port of --web.")] = 9090,
    grpc_port: Annotated[
        int,
        typer.Option(
            "--grpc-port", help="gRPC port of --web (the page reads from it), or of the viewer."
        ),
    ] = 9876,
    screenshot: Annotated[
        Path | None,
        typer.Option("--screenshot", help="Save a PNG of the viewer, drawn off-screen."),
    ] = None,
    at: Annotated[
        float | None, typer.Option("--at", help="Time shown by --screenshot, s (default: end).")
    ] = None,
    size: Annotated[
        str, typer.Option("--size", help="--screenshot size in points, WIDTHxHEIGHT.")
    ] = "1600x900",
    bind: Annotated[str, BIND_OPTION] = "127.0.0.1",
) -> None:
    """Show a log in the Rerun viewer: robots in 3-D, forces, trajectories, events.

    With no display (an ssh session) use --web, --save, --connect or --screenshot."""
    chosen = [
        name
        for name, on in (
            ("--save", save is not None),
            ("--connect", connect is not None),
            ("--web", web),
            ("--screenshot", screenshot is not None),
        )
        if on
    ]
    if len(chosen) > 1:
        _err(f"error: give one of {', '.join(chosen)}, not several")
        raise typer.Exit(EXIT_CONFIG)
    if at is not None and screenshot is None:
        _err("error: --at is the time shown by --screenshot; give --screenshot FILE.png too")
        raise typer.Exit(EXIT_CONFIG)
    _check_log_arg(log)
    for option, out in (("--save", save), ("--screenshot", screenshot)):
        if out is not None and out.is_dir():
            _err(f"error: {option} {out} is a folder; give a file name")
            raise typer.Exit(EXIT_CONFIG)
        if out is not None and not out.parent.is_dir():
            _err(f"error: {option} {out}: no folder {out.parent}")
            raise typer.Exit(EXIT_CONFIG)
    import time
    import warnings

    from coopgrasp.recording.scan import DecompressionBombError
    from coopgrasp.replay import viewer

    viewer.quiet_sdk_logs()
    try:
        ports = (web_port, grpc_port, viewer.bind_address(bind))
    except viewer.ViewerError as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    choices = REPLAY_CHOICES.format(log=log)
    if not chosen:
        why = viewer.no_display()
        if why is not None:
            _err(f"error: the Rerun viewer cannot open a window here: {why}\n{choices}")
            raise typer.Exit(EXIT_CONFIG)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            where = _replay_to(log, save, connect, web, ports, screenshot, at, size)
        except viewer.ViewerError as exc:
            extra = f"\n{choices}" if not chosen else ""
            _err(f"error: {exc}{extra}")
            raise typer.Exit(EXIT_CONFIG) from None
        except viewer.ViewerGone as exc:
            _err(f"error: {exc}")
            raise typer.Exit(EXIT_FAILED) from None
        except DecompressionBombError as exc:
            _err(f"error: {exc}")
            raise typer.Exit(EXIT_CONFIG) from None
        except OSError as exc:
            raise _write_failed(save or screenshot, exc) from None
        except RuntimeError as exc:  # Rerun's own I/O errors (e.g. "No space left on device")
            if save is None:
                raise
            save.unlink(missing_ok=True)
            _err(f"error: cannot write {save}: {exc}")
            raise typer.Exit(EXIT_FAILED) from None
    for w in caught:
        _err(f"warning: {w.message}")
    if where is not None:
        typer.echo(f"{log}: {where} in {time.perf_counter() - t0:.2f} s")


def _replay_to(
    log: Path,
    save: Path | None,
    connect: str | None,
    web: bool,
    ports: tuple[int, int, str],
    screenshot: Path | None,
    at: float | None,
    size: str,
) -> str | None:
    """Do the replay the options ask for (servers on `ports`: web port, gRPC port, bind
    address); returns what was done (None: said already)."""
    from coopgrasp.replay import viewer

    web_port, grpc_port, bind = ports

    if save is not None:
        from coopgrasp.replay.rerun import replay as write_rrd

        write_rrd(log, save)
        return f"wrote {save}"
    if connect is not None:
        url = viewer.proxy_url(connect)[0]
        viewer.send_to_viewer(log, url)
        return f"sent to the Rerun viewer at {url}"
    if screenshot is not None:
        import tempfile

        from coopgrasp.replay.rerun import replay as write_rrd

        dims = _size(size)
        with tempfile.TemporaryDirectory(prefix="coopgrasp-shot-") as tmp:
            rrd = write_rrd(log, Path(tmp) / "replay.rrd")
            png, _ = viewer.screenshot(rrd, at, dims, warn=lambda m: _err(f"warning: {m}"))
        screenshot.parent.mkdir(parents=True, exist_ok=True)
        screenshot.write_bytes(png)
        return f"wrote {screenshot}"
    if web:
        import time

        server = viewer.serve_web(log, web_port, grpc_port, bind)
        typer.echo(f"{log}: serving Rerun's web viewer; open {server.page_url}")
        typer.echo(f"  {viewer.reach_hint(bind, web_port, grpc_port)}")
        typer.echo(f"  a native viewer can connect too: rerun --connect {server.grpc_url}")
        typer.echo("  Ctrl-C stops serving")
        sys.stdout.flush()
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:  # Ctrl-C is how serving ends: the command's normal end
            typer.echo("stopped serving")
            _RECEIVED.clear()
        finally:
            server.close()
        return None
    proc = viewer.start_viewer(grpc_port, bind=bind)  # a viewer already on the port is reused
    url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    viewer.send_to_viewer(log, url, proc)
    return "sent to the Rerun viewer"


@app.command()
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep YAML: a base experiment and axes.")],
    workers: Annotated[int, typer.Option("--workers", "-j", help="Parallel runs.")] = 1,
    executor: Annotated[
        str, typer.Option("--executor", help="local (processes) or ray.")
    ] = "local",
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output folder (default logs/sweeps/<name>[-<backend>])."),
    ] = None,
    backend: Annotated[str | None, BACKEND_OPTION] = None,
) -> None:
    """Run every point of a sweep (resumable) and write summary.csv and the maps."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    from coopgrasp.analysis.sweep import SweepLocked, expand, run_sweep, validate_points
    from coopgrasp.analysis.sweep_report import sweep_report
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import validate_doc, wrong_kind
    from coopgrasp.config.sweep import SweepConfig
    from coopgrasp.config.yamldoc import parse_file

    if executor not in ("local", "ray"):
        _err(f"error: --executor must be local or ray, not {executor!r}")
        raise typer.Exit(EXIT_CONFIG)
    registries = _registries()
    try:
        doc = parse_file(sweep_file)
        wrong = wrong_kind(doc, sweep_file, "sweep")
        if wrong is not None:
            raise wrong
        config = validate_doc(doc, SweepConfig)
        points = expand(config, backend)
    except ConfigError as exc:
        _err(str(exc))
        raise typer.Exit(EXIT_CONFIG) from None
    except ValueError as exc:
        _err(f"{sweep_file}: error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    problems = validate_points(config, points, registries)
    if problems:
        for p in problems:
            _err(p)
        raise typer.Exit(EXIT_CONFIG)
    default = config.name if backend is None else f"{config.name}-{backend}"
    folder = out if out is not None else Path("logs") / "sweeps" / default
    console = Console(stderr=True)
    plain = None
    if not console.is_terminal:  # a CI log or a pipe: a line every few seconds, not a bar
        from coopgrasp.api import plain_progress

        plain = plain_progress(
            lambda done, total, wall_s: f"{config.name}: {done} / {total} points, {wall_s:.0f} s"
        )
    with Progress(
        TextColumn(f"[bold]{config.name}[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
    ) as bar:
        task = bar.add_task("sweep", total=len(points))
        try:
            rows = run_sweep(
                config,
                folder,
                backend=backend,
                workers=workers,
                executor=executor,
                progress=plain
                or (lambda done, total: bar.update(task, completed=done, total=total)),
            )
        except SweepLocked as exc:
            _err(f"error: {exc}")
            raise typer.Exit(EXIT_CONFIG) from None
        except OSError as exc:  # a full disk, an output folder that cannot be made
            raise _write_failed(folder, exc) from None
    failed = [r for r in rows if r.get("status") == "failed"]
    try:
        _, region = sweep_report(folder)
    except OSError as exc:
        raise _write_failed(folder, exc) from None
    typer.echo(f"{len(rows)} runs in {folder} (summary.csv, map_*.pdf/png, report.md): {region}")
    for r in failed:
        typer.echo(f"  failed: point {r['point']}: {r.get('error', '')}", err=True)


@log_app.command("info")
def log_info_cmd(log: Annotated[Path, typer.Argument(help="An MCAP log.")]) -> None:
    """Topics, message counts, duration, metadata; warns about an unfinalized log."""
    from coopgrasp.recording.tools import DecompressionBombError, log_info

    _check_log_arg(log)
    try:
        info = log_info(log)
    except DecompressionBombError as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    fix = f"`coopgrasp log recover {log} OUT.mcap` writes a finalized copy"
    if not info.finalized:
        _err(f"warning: {log} is unfinalized (no intact summary: cut short?); {fix}")
    for line in info.damage:
        _err(f"warning: {log}: {line}")
    for line in info.mismatches:
        _err(f"warning: {log}: counts disagree: {line}")
    if info.orphans:
        _err(f"warning: {log}: {info.orphans} messages on channels whose definition is damaged")
    typer.echo(f"{log}: profile {info.profile!r}, library {info.library!r}")
    typer.echo(f"  {info.messages} messages over {info.duration_s:.3f} s")
    width = max((len(t) for t in info.topics), default=0)
    for topic, (msg_type, count) in sorted(info.topics.items()):
        typer.echo(f"  {topic:<{width}}  {count:>8}  {msg_type}")
    for name, data in info.metadata.items():
        typer.echo(f"  metadata {name}: " + ", ".join(f"{k}={v}" for k, v in data.items()))
    typer.echo(f"  attachments: {', '.join(info.attachments) or '-'}")


@log_app.command("recover")
def log_recover_cmd(
    src: Annotated[Path, typer.Argument(help="A damaged or unfinalized MCAP log.")],
    dst: Annotated[Path, typer.Argument(help="Where to write the finalized copy.")],
) -> None:
    """Copy every complete record into a finalized, indexed log."""
    from coopgrasp.recording.tools import log_info, recover

    _check_log_arg(src)
    if dst.is_dir():
        _err(f"error: {dst} is a folder; give a file name for the recovered log")
        raise typer.Exit(EXIT_CONFIG)
    if not dst.parent.is_dir():
        _err(f"error: cannot write {dst}: no folder {dst.parent}")
        raise typer.Exit(EXIT_CONFIG)
    try:
        before = log_info(src)
        after = recover(src, dst)
    except ValueError as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    except OSError as exc:
        raise _write_failed(dst, exc) from None
    for line in after.dropped:
        _err(f"dropped: {line}")
    typer.echo(
        f"{dst}: {after.messages} messages over {after.duration_s:.3f} s recovered "
        f"({'finalized' if before.finalized else 'unfinalized'} source; "
        f"{len(after.attachments)} attachments"
        + (f"; {len(after.dropped)} damaged parts dropped" if after.dropped else "")
        + ")"
    )


@app.command()
def emulate(
    experiment: Annotated[Path, typer.Argument(help="Hardware experiment YAML file.")],
    robot: Annotated[
        list[str] | None,
        typer.Option("--robot", help="Emulate only this robot (repeatable; default: all)."),
    ] = None,
    port: Annotated[
        list[str] | None,
        typer.Option("--port", help="NAME=PATH: link robot NAME's pty here (repeatable)."),
    ] = None,
    fault: Annotated[
        list[str] | None,
        typer.Option(
            "--fault",
            help="Inject KIND[:ROBOT]@START[+DURATION][%PERCENT] (disconnect, stall, drop, crc, "
            "stuck; seconds after ENABLE), e.g. crc@5+1%20 (repeatable).",
        ),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a config value: path.to.key=value (repeatable)."),
    ] = None,
    free_run: Annotated[
        bool, typer.Option("--free-run", help="Devices tick on their own clock, not on commands.")
    ] = False,
    watchdog_ms: Annotated[
        int, typer.Option("--watchdog-ms", help="Device watchdog: motors off after this.")
    ] = 50,
    duration: Annotated[
        float | None, typer.Option("--duration", help="Stop after this many seconds.")
    ] = None,
    protocol_version: Annotated[int, typer.Option("--protocol-version", hidden=True)] = 1,
    record_commands: Annotated[
        Path | None,
        typer.Option(
            "--record-commands",
            help="At exit, write every COMMAND's arrival here (CSV: robot, seq, read_ns: the "
            "host-wide monotonic clock, ns).",
        ),
    ] = None,
) -> None:
    """Emulate the experiment's robot boards on ptys, with pybullet behind them."""
    import math
    import signal

    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment
    from coopgrasp.core.errors import BuildError
    from coopgrasp.emulate.faults import parse_fault
    from coopgrasp.emulate.server import Emulator

    registries = _registries()
    try:
        faults = [parse_fault(f) for f in fault or []]
        ports = dict(p.split("=", 1) for p in port or [])
    except ValueError as exc:
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_CONFIG) from None
    try:
        loaded = load_experiment(experiment, registries, list(set_ or []))
        emu = Emulator(
            loaded.model,
            registries,
            robots=list(robot or []) or None,
            ports=ports,
            faults=faults,
            free_run=free_run,
            watchdog_ms=watchdog_ms,
            protocol_version=protocol_version,
            log=lambda line: typer.echo(line) or sys.stdout.flush(),
            record_commands=record_commands is not None,
        )
    except ConfigError as exc:
        _err(str(exc))
        raise typer.Exit(EXIT_CONFIG) from None
    except BuildError as exc:
        _err(str(ConfigError([loaded.problem(exc.path, exc.message)])))
        raise typer.Exit(EXIT_CONFIG) from None
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    try:
        emu.open()
    except OSError as exc:
        emu.close()
        _err(f"error: {exc}")
        raise typer.Exit(EXIT_FAILED) from None
    try:
        mode = "free-running" if free_run else "command-synchronous"
        for d in emu.devices:
            typer.echo(f"{d.name}: {d.pty_name} linked at {d.link} ({mode}, {d.baud} baud)")
        if emu.object_fixed:
            typer.echo("the object is clamped in place (not every robot is emulated here)")
        typer.echo("ready")
        sys.stdout.flush()
        emu.serve(duration if duration is not None else math.inf, lambda: bool(stop))
    finally:
        emu.close()
        if record_commands is not None:
            with open(record_commands, "w") as out:
                out.write("robot,seq,read_ns\n")
                for d in emu.devices:
                    pairs = zip(d.arrivals[0::2], d.arrivals[1::2], strict=True)
                    out.writelines(f"{d.name},{seq},{ns}\n" for seq, ns in pairs)
    for d in emu.devices:
        typer.echo(
            f"{d.name}: {d.commands} commands, {d.frames_sent} frames sent, "
            f"{emu.steps} physics ticks"
        )


@app.command()
def calibrate(
    experiment: Annotated[Path, typer.Argument(help="Experiment YAML.")],
    robot: Annotated[str, typer.Option("--robot", help="The robot whose force channel.")],
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="Override: path.to.key=value (repeatable).")
    ] = None,
) -> None:
    """Run the robot's sensor calibration procedure (robots.NAME.sensor.calibration.procedure):
    on the sensor model in simulation, at the bench on hardware (the terminal asks for each
    load). Prints what to put in the experiment file."""
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment
    from coopgrasp.core.errors import BuildError
    from coopgrasp.pipeline import calibrate as cal

    registries = _registries()
    try:
        loaded = load_experiment(experiment, registries, overrides=list(set_ or []))
        try:
            if loaded.model.backend.type == "hardware":

                def ask(text: str) -> None:
                    typer.echo(text, nl=False)
                    input()

                result, block = cal.on_hardware(loaded, registries, robot, ask)
                where = f"robots.{robot}.driver"
            else:
                result = cal.simulated(loaded, registries, robot)
                block, where = cal.fit_block(result), f"robots.{robot}.sensor.calibration"
        except BuildError as exc:
            raise ConfigError([loaded.problem(exc.path, exc.message)]) from None
    except ConfigError as exc:
        _err(str(exc))
        raise typer.Exit(EXIT_CONFIG) from None
    except (cal.CalibrationFailed, EOFError) as exc:
        _err(f"error: calibration of {robot}: {exc or 'the terminal closed'}")
        raise typer.Exit(EXIT_FAILED) from None
    loads = ", ".join(f"{w:g}" for w in result.loads_n)
    readings = ", ".join(f"{r:.4f}" for r in result.readings_n)
    typer.echo(f"loads {loads} N read {readings} N (the loop's middle); put under {where}:")
    typer.echo(f"  {block}")


@app.command()
def plugins() -> None:
    """List every registered component type by kind, with where it comes from."""
    registries = _registries()
    for reg in registries.all():
        typer.echo(f"{reg.kind}:")
        for entry in reg:
            origin = "" if entry.origin == "coopgrasp" else f"  [{entry.origin}]"
            typer.echo(f"  {entry.tag:<24} {entry.summary}{origin}")
    if registries.plugins:
        typer.echo(f"plugins loaded: {', '.join(registries.plugins)}")


@app.command()
def schema(
    sweep: Annotated[bool, typer.Option("--sweep", help="The schema of a sweep file.")] = False,
    robot: Annotated[bool, typer.Option("--robot", help="The schema of a robot.yaml.")] = False,
) -> None:
    """Print the JSON Schema of an experiment file (or a sweep file, or a robot.yaml) for editor
    completion and checks; docs/experiment-files.md says how to point an editor at it."""
    import json

    from coopgrasp.config.schema import RobotSpec, editor_schema, experiment_model

    if sweep and robot:
        _err("error: give --sweep or --robot, not both")
        raise typer.Exit(EXIT_CONFIG)
    if sweep:
        from coopgrasp.config.sweep import SweepConfig

        doc = editor_schema(SweepConfig, "coopgrasp sweep file")
    elif robot:
        doc = editor_schema(RobotSpec, "coopgrasp robot.yaml")
    else:
        doc = editor_schema(experiment_model(_registries()), "coopgrasp experiment file")
    typer.echo(json.dumps(doc, indent=2))


def main() -> None:
    """Console-script entry point: the command's exit code, 128 + the first signal if one
    interrupted it (whatever became of its exception), and no traceback for that."""
    _STATE["phase"] = "work"
    _install_handlers()
    code: int = 0
    try:
        app()
    except SystemExit as exc:  # typer's exit (a KeyboardInterrupt that escaped: 130)
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    except BaseException:
        if not _RECEIVED:
            raise  # a bug, not a signal: its traceback
        code = EXIT_FAILED
    if _RECEIVED:
        code = 128 + _RECEIVED[0]
        if not _STATE["said"]:
            with contextlib.suppress(Exception):
                _err(f"interrupted (signal {_RECEIVED[0]})")
    _exit(code)


def _exit(code: int) -> None:
    """Exit with `code`: a signal from here on exits with it too (the command is over), and
    during the interpreter's finalisation (which resets Python handlers to the default, where
    a signal would kill the process) signals are ignored."""
    import atexit

    _STATE["code"], _STATE["phase"] = code, "exit"
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()

    def ignore() -> None:  # runs first among the exit handlers (registered last)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    atexit.register(ignore)
    sys.exit(code)


if __name__ == "__main__":
    main()
