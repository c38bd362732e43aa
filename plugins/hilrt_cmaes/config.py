"""Options of the ``cmaes`` optimiser, apart from the optimiser so that listing plugins or validating an
experiment does not import pycma (which pulls in scipy.stats and matplotlib: ≈ 0.9 s)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

# Options this wrapper owns; setting them through ``cma_options`` would break seeding or the no-files promise.
_RESERVED = {
    "seed",
    "randn",
    "bounds",
    "popsize",
    "CMA_stds",
    "verbose",
    "verb_disp",
    "verb_log",
    "verb_filenameprefix",
    "signals_filename",
}


class CMAESConfig(BaseModel):
    """Options of the ``cmaes`` optimiser (the keys beside ``name`` in ``optimizer:``)."""

    model_config = ConfigDict(extra="forbid")

    sigma0: float = Field(
        1.0, gt=0.0, description="initial step size in the normalised space (seed: 0.85 / 1.0)"
    )
    popsize: int | None = Field(None, ge=2, description="rollouts per generation; default 4 + ⌊3 ln d⌋")
    bounds: bool = Field(True, description="respect the codec's bounds (pycma's BoundTransform)")
    active: bool = Field(True, description="active CMA (negative covariance update)")
    restarts: Literal["none", "ipop", "bipop"] = Field(
        "none",
        description="when pycma signals a stall (tolfun, tolx, …): restart from x0 with a doubled population (ipop), "
        "or alternate that with small-population, small-σ runs (bipop); none: keep asking the stalled strategy",
    )
    sigma_on_learned: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="multiply σ by this once the run's mean first hits (the runner's on_learned): from "
        "finding the hitting region to centring the mean in it; none: pycma's σ throughout",
    )
    max_restarts: int = Field(9, ge=0, description="restarts at most")
    incpopsize: float = Field(2.0, gt=1.0, description="population factor of each large-regime restart")
    verbose: bool = Field(False, description="print pycma's one-line progress every generation")
    log_dir: str | None = Field(None, description="write pycma's data files (outcmaes) here; none by default")
    cma_options: dict[str, Any] = Field(
        default_factory=dict, description="further pycma options, passed as given (e.g. tolx, CMA_diagonal)"
    )

    @field_validator("cma_options")
    @classmethod
    def _not_reserved(cls, v: dict[str, Any]) -> dict[str, Any]:
        clash = sorted(set(v) & _RESERVED)
        if clash:
            raise ValueError(
                f"cma_options may not set {', '.join(clash)}: they are options of this plugin or fixed by it"
            )
        import cma  # only when pass-through options are given

        known = set(cma.CMAOptions())
        unknown = sorted(set(v) - known)
        if unknown:
            raise ValueError(f"unknown pycma option(s) {', '.join(unknown)}")
        return v
