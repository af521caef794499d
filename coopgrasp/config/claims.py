"""What an experiment claims (its `expect:` block): the figures a run must meet to count.

Each field is one claim, judged by `coopgrasp.analysis.claims` at the end of `coopgrasp run`
and by `coopgrasp report` from the log alone; an unmet claim fails the run (exit 1) and is
named. A field left out is not claimed. Forces in N, times in s (simulation time), lengths in m.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from coopgrasp.config.base import Config


class GraspHeldClaim(Config):
    """The grasp is never lost: once every finger touches, no finger's true force stays near
    zero for `lost_for_s`, and the object never drops more than `max_drop_m` along gravity
    (world -z). A `grasp.lost` event in the log is a loss too (one judgement for the project:
    `coopgrasp.analysis.grasp.grasp_loss`)."""

    lost_force_fraction: float = Field(0.05, gt=0, lt=1)  # "near zero": below this x F_r
    lost_for_s: float = Field(0.2, gt=0)  # ... continuously for this long
    max_drop_m: float = Field(0.005, gt=0)  # drop along gravity since the grasp began


def _one_bound(claim: Any) -> Any:
    if (claim.within_s is None) == (claim.within_time_constants is None):
        raise ValueError("give exactly one of within_s and within_time_constants")
    return claim


class SettlingClaim(Config):
    """Every measured force enters the band F_r +- band_fraction F_r and stays there (until the
    first perturbation) by `within_s` after the start of the run, or by
    `within_time_constants` x tau after every finger touches, tau the slowest closed-form time
    constant over the declared uncertainty (`uncertain:`, docs/claims.md)."""

    band_fraction: float = Field(0.05, gt=0)  # half-width of the band, as a fraction of F_r
    within_s: float | None = Field(None, gt=0)  # settled by this time (s from the start), or
    within_time_constants: float | None = Field(None, gt=0)  # ... by this many tau after
    # the last finger's first contact

    _bound = model_validator(mode="after")(_one_bound)


class RecoveryClaim(Config):
    """After each `after_event` event, every measured force is back in F_r +- band within
    `within_s` (or `within_time_constants` x tau) and stays there until the next perturbation
    or the end."""

    after_event: str = "push_object.start"  # the event name (as in the log) that perturbs
    band_fraction: float = Field(0.05, gt=0)  # half-width of the band, as a fraction of F_r
    within_s: float | None = Field(None, gt=0)  # recovered within this long after the event
    # (s), or
    within_time_constants: float | None = Field(None, gt=0)  # ... within this many tau (the
    # slowest closed-form time constant over `uncertain:`)

    _bound = model_validator(mode="after")(_one_bound)


class SeparationClaim(Config):
    """H < W - margin_m while every finger touches after the support is gone (the paper's
    Figs. 9 and 12: the fingers end closer than the block is wide)."""

    margin_m: float = Field(0.0, ge=0)  # H must stay at least this far below W


class PeakForceClaim(Config):
    """No measured force exceeds `max_n` over the whole run (first contact overshoots)."""

    max_n: float = Field(gt=0)  # bound on every robot's peak measured force (N)


class ForceRmsClaim(Config):
    """The RMS force error of every robot over a window is below `max_n`."""

    window_s: tuple[float, float]  # [start, end] of the window (s)
    max_n: float = Field(gt=0)  # RMS bound (N)
    signal: Literal["measured", "true"] = "measured"  # which force: the sensor's or the true one

    @field_validator("signal", mode="before")
    @classmethod
    def _yaml_true(cls, value: Any) -> Any:
        return "true" if value is True else value  # YAML reads a bare `true` as a boolean

    @model_validator(mode="after")
    def _ordered(self) -> ForceRmsClaim:
        if not self.window_s[0] < self.window_s[1]:
            raise ValueError("window_s must be [start, end] with start < end")
        return self


class TrueForceClaim(Config):
    """The mean TRUE contact force of every robot over each window is within
    +- tolerance_fraction of F_r (what the object feels, not what the sensor says)."""

    windows_s: list[tuple[float, float]] = Field(min_length=1)  # [start, end] windows (s)
    tolerance_fraction: float = Field(0.03, gt=0)  # allowed relative error of the mean

    @model_validator(mode="after")
    def _ordered(self) -> TrueForceClaim:
        if any(not a < b for a, b in self.windows_s):
            raise ValueError("each window must be [start, end] with start < end")
        return self


class FrictionMarginClaim(Config):
    """Every contact stays inside its friction cone with a margin while holding (from the
    support's withdrawal, or the first contact without one): the recorded |f_t| / (mu f_n)
    stays below 1 - min_margin (needs a backend that reports the true contacts)."""

    min_margin: float = Field(gt=0, lt=1)  # required distance from the cone's edge (fraction)


def _range(value: tuple[float, float] | None) -> tuple[float, float] | None:
    if value is not None and not 0 < value[0] <= value[1]:
        raise ValueError("give [min, max] with 0 < min <= max")
    return value


class UncertainConfig(Config):
    """What the experiment does not know, as ranges: the claims whose bounds follow from the
    closed-form time constants (settling, recovery with `within_time_constants`) and the
    delay check of `coopgrasp validate` hold over these (docs/claims.md). A range left out
    is the experiment's own value."""

    stiffness_n_per_m: tuple[float, float] | None = None  # [min, max] of the true K_o (N/m)
    position_error_m: float | None = Field(None, ge=0)  # how far the object may be from
    # where the planner believes it (m, any direction): first contact moves, tau does not
    friction: tuple[float, float] | None = None  # [min, max] of the true friction mu

    _k = field_validator("stiffness_n_per_m", "friction")(_range)


def _flag(value: Any) -> Any:
    """`grasp_held: true` claims with the defaults; `false` or null claims nothing."""
    if value is True:
        return {}
    if value is False:
        return None
    return value


class ExpectConfig(Config):
    """The claims of an experiment; each one left out is not claimed."""

    grasp_held: GraspHeldClaim | None = None  # the grasp is never lost
    settling: SettlingClaim | None = None  # forces settle into a band within a time
    recovery: RecoveryClaim | None = None  # ... and recover after each perturbation
    separation_below_width: SeparationClaim | None = None  # H < W while holding
    peak_force: PeakForceClaim | None = None  # a bound on the peak measured force
    force_error_rms: list[ForceRmsClaim] = []  # RMS force error bounds over windows
    true_force: TrueForceClaim | None = None  # the true force's mean near F_r over windows
    friction_margin: FrictionMarginClaim | None = None  # contacts inside the friction cone

    @field_validator("grasp_held", "separation_below_width", mode="before")
    @classmethod
    def _flags(cls, value: Any) -> Any:
        return _flag(value)

    @property
    def any(self) -> bool:
        """Whether anything is claimed."""
        return bool(self.model_dump(exclude_defaults=True))
