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


def _true_force(c: Any, data: Any, t: np.ndarray, fr: np.ndarray, names: list[str], end_s: float):
    """The true_force claim: each window's mean true force against F_r."""
    if end_s < max(b for _, b in c.windows_s) - 1e-9:
        return ClaimResult(
            "true_force", None, f"not judged: the run ends at {end_s:.2f} s, before its windows"
        )
    ft = data.force_true[: t.size]
    parts, worst_rel, ok = [], 0.0, True
    for a, b in c.windows_s:
        win = (t >= a) & (t <= b)
        if not win.any() or not np.isfinite(ft[win]).all():
            ok = False
            parts.append(f"{a:g}-{b:g} s: no true force")
            continue
        means = np.mean(ft[win], axis=0)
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
    n = data.count
    t = data.t_s[:n]
    force = data.force[:n]
    fref = data.force_ref[:n]
    names = list(data.robot_names)
    fr = np.abs(fref[-1]) if n else np.ones(len(names))
    perturb = sorted(e.t_s for e in events if e.name in PERTURBATIONS)
    until = perturb[0] if perturb else np.inf
    # the run's end: its last tick's time plus one period (a 40 s run's last tick is 39.999 s)
    end_s = float(t[-1]) + (float(t[1] - t[0]) if n > 1 else 0.0) if n else 0.0
    out: list[ClaimResult] = []

    if expect.grasp_held is not None:
        loss = grasp_loss(data, events, expect.grasp_held)
        if loss is None:
            out.append(ClaimResult("grasp_held", True, "held to the end of the run"))
        else:
            out.append(ClaimResult("grasp_held", False, f"lost at {loss.t_s:.3f} s: {loss.reason}"))

    if expect.settling is not None:
        c = expect.settling
        pre = t < until
        times = [
            settling_time(t[pre], force[pre, i] - fref[pre, i], c.band_fraction * fr[i])
            for i in range(len(names))
        ]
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
        starts = sorted(e.t_s for e in events if e.name == c.after_event)
        if not starts:
            out.append(
                ClaimResult("recovery", None, f"not judged: no {c.after_event} event in the run")
            )
        else:
            bounds = sorted({*perturb, *starts})
            worst_all: list[float | None] = []
            parts = []
            for tp in starts:
                later = [b for b in bounds if b > tp]
                seg = (t >= tp) & (t < (later[0] if later else np.inf))
                rec = []
                for i in range(len(names)):
                    s = settling_time(t[seg], force[seg, i] - fref[seg, i], c.band_fraction * fr[i])
                    rec.append(None if s is None else s - tp)
                worst_all.append(_worst(rec))
                parts.append(f"after {tp:.2f} s: {_per_robot(names, rec, 's', 2)}")
            worst = _worst(worst_all)
            short = end_s < starts[-1] + c.within_s  # the last one too close to the end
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
        sep = data.separation[:n] if data.separation is not None else None
        withdrawn = [e.t_s for e in events if e.name == "withdraw_support"]
        touching = np.all(force > CONTACT * np.maximum(fref, 1e-3), axis=1)
        hold = touching & (t >= (withdrawn[0] if withdrawn else 0.0))
        if sep is None or width_m is None or not np.isfinite(sep).any():
            out.append(
                ClaimResult("separation_below_width", False, "no opposing pair: H is not defined")
            )
        elif not hold.any():
            out.append(ClaimResult("separation_below_width", False, "the fingers never held"))
        else:
            h_max = float(np.max(sep[hold]))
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
        peaks = [float(np.max(force[:, i])) if n else 0.0 for i in range(len(names))]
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
        win = (t >= c.window_s[0]) & (t <= c.window_s[1])
        f = force if c.signal == "measured" else data.force_true[:n]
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
        err = f[win] - fref[win]
        if not np.isfinite(err).all():
            out.append(ClaimResult(name, False, f"the {c.signal} force is not known here"))
            continue
        rms = np.sqrt(np.mean(err**2, axis=0)).tolist()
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
        out.append(_true_force(expect.true_force, data, t, fr, names, end_s))

    if expect.friction_margin is not None:
        c = expect.friction_margin
        usage = cone_usage(data, events, friction)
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
