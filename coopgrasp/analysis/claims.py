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
        self.until = self.perturb[0] if self.perturb else np.inf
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
        bounds = sorted({*self.perturb, *starts})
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

    def peaks(self) -> list[float]:
        f, n = self.force, self.n
        return [float(np.max(f[:, i])) if n else 0.0 for i in range(len(self.names))]

    def _window(self, window: tuple[float, float], signal: str) -> tuple[np.ndarray, ...]:
        win = (self.t >= window[0]) & (self.t <= window[1])
        f = self.force if signal == "measured" else self.data.force_true[: self.n]
        return f[win], self.fref[win]

    def cone_usage(self) -> Any:
        return cone_usage(self.data, self.events, self.friction)


def _true_force(c: Any, fig: Any) -> ClaimResult:
    """The true_force claim: each window's mean true force against F_r."""
    names, fr, end_s = fig.names, fig.fr, fig.end_s
    if end_s < max(b for _, b in c.windows_s) - 1e-9:
        return ClaimResult(
            "true_force", None, f"not judged: the run ends at {end_s:.2f} s, before its windows"
        )
    parts, worst_rel, ok = [], 0.0, True
    for a, b in c.windows_s:
        means = fig.true_means((a, b))
        if means is None:
            ok = False
            parts.append(f"{a:g}-{b:g} s: no true force")
            continue
        rel = (means - fr) / np.maximum(fr, 1e-9)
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


def check_claims(
    expect: ExpectConfig,
    data: Any,
    events: list[Any],
    width_m: float | None,
    friction: float | None = None,
) -> list[ClaimResult]:
    """Every declared claim of `expect`, judged on one run (`data`: History or LogData);
    `friction` is the object's coefficient mu (for the friction-cone margin)."""
    return judge_claims(expect, ArrayFigures(data, events, friction), width_m, friction)


def judge_claims(
    expect: ExpectConfig, fig: Any, width_m: float | None, friction: float | None = None
) -> list[ClaimResult]:
    """Every declared claim of `expect`, judged on a run's figures (`ArrayFigures`, or a
    ring History's analysis.digest.Digest)."""
    names, end_s, until = fig.names, fig.end_s, fig.until
    out: list[ClaimResult] = []

    if expect.grasp_held is not None:
        loss = fig.grasp_loss(expect.grasp_held)
        if loss is None:
            out.append(ClaimResult("grasp_held", True, "held to the end of the run"))
        else:
            out.append(ClaimResult("grasp_held", False, f"lost at {loss.t_s:.3f} s: {loss.reason}"))

    if expect.settling is not None:
        c = expect.settling
        times = fig.settling(c.band_fraction)
        worst = _worst(times)
        short = end_s < min(c.within_s, until)  # cut short: "stays" cannot be told
        out.append(
            ClaimResult(
                "settling",
                None if short else worst is not None and worst <= c.within_s,
                f"into +-{c.band_fraction * 100:g} % of F_r at "
                f"{_per_robot(names, times, 's', 2)} (claimed by {c.within_s:g} s)",
                worst,
            )
        )

    if expect.recovery is not None:
        c = expect.recovery
        recovered = fig.recovery(c.after_event, c.band_fraction)
        if not recovered:
            out.append(
                ClaimResult("recovery", None, f"not judged: no {c.after_event} event in the run")
            )
        else:
            worst_all = [_worst(rec) for _, rec in recovered]
            parts = [f"after {tp:.2f} s: {_per_robot(names, rec, 's', 2)}" for tp, rec in recovered]
            worst = _worst(worst_all)
            short = end_s < recovered[-1][0] + c.within_s  # the last one too close to the end
            out.append(
                ClaimResult(
                    "recovery",
                    None if short else worst is not None and worst <= c.within_s,
                    f"back in +-{c.band_fraction * 100:g} % of F_r {'; '.join(parts)} "
                    f"(claimed within {c.within_s:g} s)",
                    worst,
                )
            )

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
