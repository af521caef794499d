"""Judge an experiment's declared claims (`expect:`, config/claims.py) against a run.

From the run's arrays alone (the live `History` or a log read back, `LogData`) and its events,
so `coopgrasp run`, `coopgrasp report` and sweeps judge the same way. Every claim gives a
pass/fail and the figure it was judged on; a claim that cannot be judged (the data it needs is
not in the run, or the event it follows never happened) fails and says why.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coopgrasp.analysis.contacts import cone_usage
from coopgrasp.analysis.grasp import CONTACT, grasp_loss
from coopgrasp.analysis.metrics import PERTURBATIONS, settling_time
from coopgrasp.config.claims import ExpectConfig
from coopgrasp.control.bounds import TimeConstant

STOP = "safety.safe_stop"


@dataclass(frozen=True)
class ClaimResult:
    """One claim's verdict."""

    name: str  # the claim's key in `expect:` (e.g. grasp_held, force_error_rms[0])
    passed: bool | None  # met? (None: not judged, the run did not reach the time it is about)
    figure: str  # the measured figure against the claimed bound, in words
    value: float | None = None  # the worst measured figure (units in `figure`), if numeric

    def __post_init__(self) -> None:
        # plain Python values (numpy's bool and float are not `True` and not JSON)
        if self.passed is not None:
            object.__setattr__(self, "passed", bool(self.passed))
        if self.value is not None:
            object.__setattr__(self, "value", float(self.value))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return asdict(self)


def failed(results: list[ClaimResult]) -> list[ClaimResult]:
    """The claims not met (not-judged ones are not failures)."""
    return [r for r in results if r.passed is False]


def _worst(values: list[float | None], larger_is_worse: bool = True) -> float | None:
    known = [v for v in values if v is not None]
    if len(known) < len(values) or not known:
        return None
    return max(known) if larger_is_worse else min(known)


def _per_robot(names: list[str], values: list[float | None], unit: str, digits: int) -> str:
    return ", ".join(
        f"{n} {'never' if v is None else f'{v:.{digits}f} {unit}'}"
        for n, v in zip(names, values, strict=True)
    )


class WindowFigures:
    """The claims' figures over a time window, from the (F, F_r) rows a subclass's `_window`
    gives: the run's arrays (ArrayFigures) or its digest (analysis/digest.py)."""

    def _window(self, window: tuple[float, float], signal: str) -> tuple[np.ndarray, ...]:
        """(F, F_r) of every robot at the ticks in window (s), F 'measured' or 'true' (N)."""
        raise NotImplementedError

    def error_rms(self, window: tuple[float, float], signal: str) -> list[float] | None:
        """Each robot's RMS of F - F_r over the window (None: the force is not known there)."""
        f, fref = self._window(window, signal)
        err = f - fref
        if not np.isfinite(err).all():
            return None
        return np.sqrt(np.mean(err**2, axis=0)).tolist()

    def true_means(self, window: tuple[float, float]) -> np.ndarray | None:
        """Each robot's mean true force over the window (None: not known there)."""
        ft, _ = self._window(window, "true")
        if not len(ft) or not np.isfinite(ft).all():
            return None
        return np.mean(ft, axis=0)


class ArrayFigures(WindowFigures):
    """The figures the claims are judged on, from a run's arrays (a History that holds the
    whole run, or a LogData); analysis/digest.py gives the same ones from a ring History."""

    def __init__(self, data: Any, events: list[Any], friction: float | None) -> None:
        self.data, self.events, self.friction = data, events, friction
        n = self.n = data.count
        self.t = data.t_s[:n]
        self.force, self.fref = data.force[:n], data.force_ref[:n]
        self.names = list(data.robot_names)
        self.fr = np.abs(self.fref[-1]) if n else np.ones(len(self.names))
        self.perturb = sorted(e.t_s for e in events if e.name in PERTURBATIONS)
        # a safe stop ends what the claims judge, as it ends the metrics' run (one number)
        self.stops = sorted(e.t_s for e in events if e.name == STOP)
        self.until = min([*self.perturb, *self.stops], default=np.inf)
        t = self.t
        # the run's end: its last tick's time plus one period (a 40 s run's last tick is 39.999 s)
        self.end_s = float(t[-1]) + (float(t[1] - t[0]) if n > 1 else 0.0) if n else 0.0

    def grasp_loss(self, claim: Any) -> Any:
        return grasp_loss(self.data, self.events, claim)

    def _error(self, mask: np.ndarray, i: int) -> np.ndarray:
        return self.force[mask, i] - self.fref[mask, i]

    def settling(self, band_fraction: float) -> list[float | None]:
        """Each robot's settling time into +-band_fraction F_r before the first perturbation."""
        pre = self.t < self.until
        return [
            settling_time(self.t[pre], self._error(pre, i), band_fraction * self.fr[i])
            for i in range(len(self.names))
        ]

    def recovery(self, after_event: str, band_fraction: float) -> list[tuple[float, list]]:
        """(time of each `after_event`, each robot's settling time after it minus that time)."""
        t = self.t
        starts = sorted(e.t_s for e in self.events if e.name == after_event)
        bounds = sorted({*self.perturb, *self.stops, *starts})
        out = []
        for tp in starts:
            later = [b for b in bounds if b > tp]
            seg = (t >= tp) & (t < (later[0] if later else np.inf))
            rec = []
            for i in range(len(self.names)):
                s = settling_time(t[seg], self._error(seg, i), band_fraction * self.fr[i])
                rec.append(None if s is None else s - tp)
            out.append((tp, rec))
        return out

    def separation(self, width_m: float | None) -> tuple[str, float | None]:
        """('undefined' | 'never' | 'held', max H while holding)."""
        data, t, n = self.data, self.t, self.n
        sep = data.separation[:n] if data.separation is not None else None
        withdrawn = [e.t_s for e in self.events if e.name == "withdraw_support"]
        touching = np.all(self.force > CONTACT * np.maximum(self.fref, 1e-3), axis=1)
        hold = touching & (t >= (withdrawn[0] if withdrawn else 0.0))
        if sep is None or width_m is None or not np.isfinite(sep).any():
            return "undefined", None
        if not hold.any():
            return "never", None
        return "held", float(np.max(sep[hold]))

    def first_contacts(self) -> list[float | None]:
        """Each robot's first tick with its force above CONTACT x F_r, before any safe stop
        (metrics.ForceMetrics.first_contact_s)."""
        t_stop = self.stops[0] - 1e-12 if self.stops else np.inf
        t = self.data.t_ns[: self.n] / 1e9
        before = t < t_stop
        touching = self.force[before] > CONTACT * np.maximum(self.fref[before], 1e-3)
        out: list[float | None] = []
        for i in range(len(self.names)):
            hit = np.flatnonzero(touching[:, i])
            out.append(float(t[hit[0]]) if hit.size else None)
        return out

    def peaks(self) -> list[float]:
        f, n = self.force, self.n
        return [float(np.max(f[:, i])) if n else 0.0 for i in range(len(self.names))]

    def _window(self, window: tuple[float, float], signal: str) -> tuple[np.ndarray, ...]:
        win = (self.t >= window[0]) & (self.t <= window[1])
        f = self.force if signal == "measured" else self.data.force_true[: self.n]
        return f[win], self.fref[win]

    def cone_usage(self) -> Any:
        return cone_usage(self.data, self.events, self.friction)


def _zero_reference(names: list[str], fr: np.ndarray) -> str | None:
    """'cannot be judged: ...' when some robot's F_r is 0 (a band or tolerance relative to F_r
    is empty there, and an untouched object meets an absolute one vacuously)."""
    zero = [n for n, f in zip(names, fr, strict=True) if not abs(f) > 1e-12]
    if not zero:
        return None
    return (
        f"cannot be judged: F_r = 0 N for {', '.join(zero)} (no force to track: a bound "
        "relative to F_r is empty and an untouched object would meet any other)"
    )


def _empty(fig: Any, window: tuple[float, float], signal: str) -> bool:
    return len(fig._window(window, signal)[0]) == 0


def _true_force(c: Any, fig: Any) -> ClaimResult:
    """The true_force claim: each window's mean true force against F_r."""
    names, fr, end_s = fig.names, fig.fr, fig.end_s
    if end_s < max(b for _, b in c.windows_s) - 1e-9:
        return ClaimResult(
            "true_force", None, f"not judged: the run ends at {end_s:.2f} s, before its windows"
        )
    zero = _zero_reference(names, fr)
    if zero is not None:
        return ClaimResult("true_force", False, zero)
    parts, worst_rel, ok = [], 0.0, True
    for a, b in c.windows_s:
        if _empty(fig, (a, b), "true"):
            return ClaimResult(
                "true_force", False, f"cannot be judged: the window {a:g}-{b:g} s holds no tick"
            )
        means = fig.true_means((a, b))
        if means is None:
            ok = False
            parts.append(f"{a:g}-{b:g} s: no true force")
            continue
        rel = (means - fr) / fr
        worst_rel = max(worst_rel, float(np.max(np.abs(rel))))
        parts.append(
            f"{a:g}-{b:g} s: "
            + ", ".join(
                f"{nm} {m:.4f} N ({r * 100:+.1f} %)"
                for nm, m, r in zip(names, means, rel, strict=True)
            )
        )
    return ClaimResult(
        "true_force",
        ok and worst_rel <= c.tolerance_fraction,
        f"mean true force {'; '.join(parts)} "
        f"(claimed within +-{c.tolerance_fraction * 100:g} % of F_r)",
        worst_rel if ok else None,
    )


def _tau_bound(n_tau: float, tau: TimeConstant | None) -> tuple[float | None, str]:
    """(n tau in s, how it follows), or (None, why it cannot be judged)."""
    if tau is None:
        return None, "cannot be judged: no finger has the optimal admittance law (no tau)"
    if not np.isfinite(tau.tau_s):
        return None, f"cannot be judged: {tau.formula}"
    return n_tau * tau.tau_s, tau.formula


def _claimed_span(c: Any, tau: TimeConstant | None) -> tuple[float | None, str]:
    """A time claim's span (s) and how it is claimed: `within_s`, or `within_time_constants`
    tau with its formula; (None, why) when tau cannot be had."""
    if c.within_s is not None:
        return c.within_s, f"{c.within_s:g} s"
    span, formula = _tau_bound(c.within_time_constants, tau)
    if span is None:
        return None, formula
    return span, f"{c.within_time_constants:g} tau = {span:.2f} s; {formula}"


def _settling(c: Any, fig: Any, tau: TimeConstant | None) -> ClaimResult:
    """The settling claim: by `within_s`, or `within_time_constants` tau after every finger's
    first contact; not judged when the run (or its first perturbation or safe stop) ends
    before the bound and the forces had not settled by then."""
    names, end_s, until = fig.names, fig.end_s, fig.until
    zero = _zero_reference(names, fig.fr)
    if zero is not None:
        return ClaimResult("settling", False, zero)
    span, how = _claimed_span(c, tau)
    if span is None:
        return ClaimResult("settling", False, how)
    bound = span
    if c.within_s is None:  # tau counts from the last first contact
        contacts = fig.first_contacts()
        never = [n for n, t in zip(names, contacts, strict=True) if t is None]
        if never:
            return ClaimResult(
                "settling", False, f"cannot be judged: {', '.join(never)} never touched"
            )
        t_c = max(t for t in contacts if t is not None)
        bound = t_c + span
        formula = how.partition("; ")[2]
        how = (
            f"{t_c:.2f} s (the last first contact) + {c.within_time_constants:g} tau "
            f"({span:.2f} s) = {bound:.2f} s; {formula}"
        )
    times = fig.settling(c.band_fraction)
    worst = _worst(times)
    figure = (
        f"into +-{c.band_fraction * 100:g} % of F_r at {_per_robot(names, times, 's', 2)} "
        f"(claimed by {how})"
    )
    if end_s < min(bound, until):  # cut short: "stays" cannot be told
        return ClaimResult(
            "settling",
            None,
            f"not judged: the run ends at {end_s:.2f} s, before its bound "
            f"{min(bound, until):.2f} s: {figure}",
            worst,
        )
    if until < bound and worst is None:  # perturbed (or stopped) before the bound
        return ClaimResult(
            "settling",
            None,
            f"not judged: the first perturbation or stop at {until:.2f} s comes before "
            f"the bound: {figure}",
        )
    return ClaimResult("settling", worst is not None and worst <= bound, figure, worst)


def _recovery(c: Any, fig: Any, tau: TimeConstant | None) -> ClaimResult:
    """The recovery claim: within `within_s`, or `within_time_constants` tau, of each event."""
    names, end_s = fig.names, fig.end_s
    zero = _zero_reference(names, fig.fr)
    if zero is not None:
        return ClaimResult("recovery", False, zero)
    bound, how = _claimed_span(c, tau)
    if bound is None:
        return ClaimResult("recovery", False, how)
    recovered = fig.recovery(c.after_event, c.band_fraction)
    if not recovered:
        return ClaimResult("recovery", None, f"not judged: no {c.after_event} event in the run")
    worst = _worst([_worst(rec) for _, rec in recovered])
    parts = [f"after {tp:.2f} s: {_per_robot(names, rec, 's', 2)}" for tp, rec in recovered]
    figure = (
        f"back in +-{c.band_fraction * 100:g} % of F_r {'; '.join(parts)} (claimed within {how})"
    )
    short = end_s < recovered[-1][0] + bound  # the last one too close to the end
    if short:
        return ClaimResult(
            "recovery",
            None,
            f"not judged: the run ends at {end_s:.2f} s, before "
            f"{recovered[-1][0] + bound:.2f} s: {figure}",
            worst,
        )
    return ClaimResult("recovery", worst is not None and worst <= bound, figure, worst)


def check_claims(
    expect: ExpectConfig,
    data: Any,
    events: list[Any],
    width_m: float | None,
    friction: float | None = None,
    tau: TimeConstant | None = None,
) -> list[ClaimResult]:
    """Every declared claim of `expect`, judged on one run (`data`: History or LogData);
    `friction` is the object's coefficient mu (for the friction-cone margin), `tau` the
    experiment's slowest closed-form time constant (control.bounds.experiment_time_constant,
    for the bounds given in time constants)."""
    return judge_claims(expect, ArrayFigures(data, events, friction), width_m, friction, tau)


def judge_claims(
    expect: ExpectConfig,
    fig: Any,
    width_m: float | None,
    friction: float | None = None,
    tau: TimeConstant | None = None,
) -> list[ClaimResult]:
    """Every declared claim of `expect`, judged on a run's figures (`ArrayFigures`, or a
    ring History's analysis.digest.Digest)."""
    names, end_s = fig.names, fig.end_s
    out: list[ClaimResult] = []

    if expect.grasp_held is not None:
        loss = fig.grasp_loss(expect.grasp_held)
        if loss is None:
            out.append(ClaimResult("grasp_held", True, "held to the end of the run"))
        else:
            out.append(ClaimResult("grasp_held", False, f"lost at {loss.t_s:.3f} s: {loss.reason}"))

    if expect.settling is not None:
        out.append(_settling(expect.settling, fig, tau))

    if expect.recovery is not None:
        out.append(_recovery(expect.recovery, fig, tau))

    if expect.separation_below_width is not None:
        c = expect.separation_below_width
        state, h_max = fig.separation(width_m)
        if state == "undefined":
            out.append(
                ClaimResult("separation_below_width", False, "no opposing pair: H is not defined")
            )
        elif state == "never" or h_max is None or width_m is None:
            out.append(ClaimResult("separation_below_width", False, "the fingers never held"))
        else:
            out.append(
                ClaimResult(
                    "separation_below_width",
                    h_max < width_m - c.margin_m,
                    f"max H while holding {h_max * 1e3:.2f} mm against W {width_m * 1e3:.2f} mm",
                    h_max,
                )
            )

    if expect.peak_force is not None:
        c = expect.peak_force
        peaks = fig.peaks()
        out.append(
            ClaimResult(
                "peak_force",
                max(peaks) <= c.max_n,
                f"peak {_per_robot(names, peaks, 'N', 2)} (claimed <= {c.max_n:g} N)",
                max(peaks),
            )
        )

    for k, c in enumerate(expect.force_error_rms):
        name = f"force_error_rms[{k}]"
        if end_s < c.window_s[1] - 1e-9:
            out.append(
                ClaimResult(
                    name,
                    None,
                    f"not judged: the run ends at {end_s:.2f} s, inside or "
                    f"before {list(c.window_s)} s",
                )
            )
            continue
        zero = _zero_reference(names, fig.fr)
        if zero is not None:
            out.append(ClaimResult(name, False, zero))
            continue
        if _empty(fig, tuple(c.window_s), c.signal):
            out.append(
                ClaimResult(
                    name,
                    False,
                    f"cannot be judged: the window {c.window_s[0]:g}-{c.window_s[1]:g} s "
                    "holds no tick",
                )
            )
            continue
        rms = fig.error_rms(tuple(c.window_s), c.signal)
        if rms is None:
            out.append(ClaimResult(name, False, f"the {c.signal} force is not known here"))
            continue
        out.append(
            ClaimResult(
                name,
                max(rms) <= c.max_n,
                f"{c.signal} force error RMS over {c.window_s[0]:g}-{c.window_s[1]:g} s: "
                f"{_per_robot(names, rms, 'N', 4)} (claimed <= {c.max_n:g} N)",
                max(rms),
            )
        )

    if expect.true_force is not None:
        out.append(_true_force(expect.true_force, fig))

    if expect.friction_margin is not None:
        c = expect.friction_margin
        usage = fig.cone_usage()
        if friction is None or friction <= 0:
            out.append(ClaimResult("friction_margin", False, "the object's friction is unknown"))
        elif usage is None:
            out.append(
                ClaimResult(
                    "friction_margin",
                    False,
                    "the run carries no contact forces (the backend does not report them)",
                )
            )
        else:
            ratios = [u.max_fraction for u in usage]
            worst = _worst(ratios)
            margin = -np.inf if worst is None else 1.0 - worst
            out.append(
                ClaimResult(
                    "friction_margin",
                    bool(margin >= c.min_margin),
                    f"largest |f_t|/(mu f_n) while holding {_per_robot(names, ratios, '', 3)}: "
                    f"margin {margin * 100:.1f} % (claimed >= {c.min_margin * 100:g} %)",
                    None if worst is None else margin,
                )
            )
    return out
