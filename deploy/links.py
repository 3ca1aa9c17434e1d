"""Link profiles and fault profiles of a mission (docs/deploy.md, "Links").

A mission file may give each UAV's air-ground link (``[links.<uav>]``: a named profile, explicit
fields, or a profile with fields overriding it) and a list of faults (``[[faults]]``): the kill
of a node (``kill -9``) at a mission time with a restart after a delay, the router's restart, or
a partition of chosen UAVs from the ground between two mission times. ``--faults PROFILE``
applies a named profile to every UAV instead. Everything is validated here (pydantic, unknown
keys refused); :class:`LinkConfigError` names the field that is wrong.

Times are **mission seconds**; rates and delays are **real** link figures. A run at
``speed`` × real time scales them (:meth:`LinkSpec.params`): rates × speed, delays, jitter and
outage durations ÷ speed, so an 8× run over an emulated 64 kbit/s modem carries, per
simulated second, what the real modem would.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from deploy.linkproxy import LinkParams, RandomOutages


class LinkConfigError(ValueError):
    """A link or fault setting that cannot be used (the message names the field)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LinkSpec(_Strict):
    """One air-ground link (each direction alike)."""

    profile: str | None = Field(None, description="a named profile (PROFILES) to start from")
    rate_bps: Annotated[float, Field(gt=0)] | None = Field(
        None, description="bits/s; absent: unlimited"
    )
    delay_s: Annotated[float, Field(ge=0)] = Field(0.0, description="one-way delay (s)")
    jitter_s: Annotated[float, Field(ge=0)] = Field(0.0, description="extra delay 0..J (s)")
    outage_mode: Literal["hold", "reset"] = Field(
        "hold", description="hold: connections kept, nothing passes; reset: connections reset"
    )
    outages: list[tuple[float, float]] = Field(
        default_factory=list, description="outages as [start, end] mission seconds"
    )
    mean_up_s: Annotated[float, Field(gt=0)] | None = Field(
        None, description="random outages: mean time up (mission s)"
    )
    mean_down_s: Annotated[float, Field(gt=0)] | None = Field(
        None, description="random outages: mean time down (mission s)"
    )

    @model_validator(mode="after")
    def _check(self) -> LinkSpec:
        for a, b in self.outages:
            if not 0 <= a < b:
                raise ValueError(f"outages: need 0 <= start < end, got [{a}, {b}]")
        if (self.mean_up_s is None) != (self.mean_down_s is None):
            raise ValueError("mean_up_s and mean_down_s go together")
        return self

    def params(self, speed: float = 1.0) -> LinkParams:
        """The proxy's parameters in a run at ``speed`` × real time."""
        return LinkParams(
            rate_bps=self.rate_bps,
            delay_s=self.delay_s,
            jitter_s=self.jitter_s,
            outage_mode=self.outage_mode,
        ).scaled(speed)

    def schedule(self, speed: float = 1.0) -> list[tuple[float, float]]:
        """Outages in wall seconds after the mission's start."""
        return [(a / speed, b / speed) for a, b in self.outages]

    def random_outages(self, speed: float = 1.0, seed: int = 0) -> RandomOutages | None:
        if self.mean_up_s is None or self.mean_down_s is None:
            return None
        return RandomOutages(self.mean_up_s / speed, self.mean_down_s / speed, seed)


#: The named link profiles (real figures; a run at speed X scales them).
PROFILES: dict[str, LinkSpec] = {
    # a good 802.11 link at short range
    "wifi": LinkSpec(rate_bps=6e6, delay_s=0.005, jitter_s=0.002),
    # long range: low goodput, more delay, short fades (connections held)
    "degraded-wifi": LinkSpec(
        rate_bps=1e6, delay_s=0.03, jitter_s=0.02, mean_up_s=60.0, mean_down_s=2.0
    ),
    # a narrowband radio modem (the paper's case for AIIP on board)
    "radio-modem-64k": LinkSpec(rate_bps=64e3, delay_s=0.1, jitter_s=0.02),
    # a link that drops out: association lost (connections reset), back after a few seconds
    "blackouts": LinkSpec(
        rate_bps=2e6, delay_s=0.01, outage_mode="reset", mean_up_s=40.0, mean_down_s=4.0
    ),
}


class KillFault(_Strict):
    """``kill -9`` of a node process (or the router) at mission time ``t``."""

    kill: str = Field(description="node name (dacle, control, aiip-<uav>-<cam>) or router")
    t: Annotated[float, Field(ge=0)] = Field(description="mission time of the kill (s)")
    restart_after: Annotated[float, Field(ge=0)] | None = Field(
        5.0, description="mission s until the restart; absent or null: no restart"
    )


class PartitionFault(_Strict):
    """The chosen UAVs lose their links to the ground from ``t`` to ``until``."""

    partition: list[str] = Field(min_length=1, description="UAV names cut from the ground")
    t: Annotated[float, Field(ge=0)] = Field(description="mission time the partition starts (s)")
    until: float = Field(description="mission time it heals (s)")
    mode: Literal["hold", "reset"] = "hold"

    @model_validator(mode="after")
    def _check(self) -> PartitionFault:
        if not self.until > self.t:
            raise ValueError(f"until ({self.until}) must be after t ({self.t})")
        return self


Fault = KillFault | PartitionFault

#: Named fault profiles for ``--faults``: a link profile for every UAV and/or node faults.
#: Fault times suit the small test mission and the start of the Lousã search alike.
FAULT_PROFILES: dict[str, tuple[str | None, tuple[dict[str, Any], ...]]] = {
    **{name: (name, ()) for name in PROFILES},
    "kill-dacle": (None, ({"kill": "dacle", "t": 8.0, "restart_after": 5.0},)),
    "kill-aiip": (None, ({"kill": "aiip-heliv-ir", "t": 8.0, "restart_after": 5.0},)),
    "kill-router": (None, ({"kill": "router", "t": 8.0, "restart_after": 2.0},)),
    "partition": (None, ({"partition": ["*"], "t": 8.0, "until": 28.0},)),
}


def _where(exc: ValidationError, table: str) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(x) for x in err["loc"])
    field = f"{table}.{loc}" if loc else table
    return f"{field}: {err['msg']}"


def parse_link(table: str, raw: Any) -> LinkSpec:
    """One ``[links.<uav>]`` table: profile, fields, or a profile with overrides."""
    if not isinstance(raw, dict):
        raise LinkConfigError(f"{table}: must be a table")
    try:
        spec = LinkSpec.model_validate(raw)
    except ValidationError as exc:
        raise LinkConfigError(_where(exc, table)) from None
    if spec.profile is None:
        return spec
    base = PROFILES.get(spec.profile)
    if base is None:
        raise LinkConfigError(
            f"{table}.profile: unknown profile {spec.profile!r} (profiles: {', '.join(PROFILES)})"
        )
    merged = base.model_dump() | {k: v for k, v in raw.items() if k != "profile"}
    return LinkSpec.model_validate(merged | {"profile": spec.profile})


def parse_fault(table: str, raw: Any) -> Fault:
    if not isinstance(raw, dict):
        raise LinkConfigError(f"{table}: must be a table")
    cls: type[BaseModel]
    if "kill" in raw:
        cls = KillFault
    elif "partition" in raw:
        cls = PartitionFault
    else:
        raise LinkConfigError(f"{table}: a fault has either kill = NODE or partition = [UAVs]")
    try:
        return cls.model_validate(raw)  # type: ignore[return-value]
    except ValidationError as exc:
        raise LinkConfigError(_where(exc, table)) from None


def fault_profile(name: str, uavs: list[str]) -> tuple[dict[str, LinkSpec], list[Fault]]:
    """``--faults NAME``: the links of every UAV and the node faults it stands for."""
    if name not in FAULT_PROFILES:
        raise LinkConfigError(
            f"--faults: unknown profile {name!r} (profiles: {', '.join(FAULT_PROFILES)})"
        )
    link, faults = FAULT_PROFILES[name]
    links = {u: PROFILES[link].model_copy(update={"profile": link}) for u in uavs} if link else {}
    out: list[Fault] = []
    for i, f in enumerate(faults):
        f = dict(f)
        if f.get("partition") == ["*"]:
            f["partition"] = list(uavs)
        out.append(parse_fault(f"--faults {name} #{i + 1}", f))
    return links, out


def check_against_mission(
    links: dict[str, LinkSpec],
    faults: list[Fault],
    *,
    uavs: list[str],
    nodes: list[str],
    max_time: float,
    where: str,
) -> None:
    """Names that exist and times within the mission (``where`` prefixes the message)."""
    for uav, spec in links.items():
        if uav not in uavs:
            raise LinkConfigError(f"{where}links.{uav}: no such UAV (UAVs: {', '.join(uavs)})")
        for a, b in spec.outages:
            if b > max_time:
                raise LinkConfigError(
                    f"{where}links.{uav}.outages: [{a}, {b}] ends after the mission's end "
                    f"(max_time {max_time:g} s)"
                )
    for i, f in enumerate(faults):
        table = f"{where}faults #{i + 1}"
        if f.t > max_time:
            raise LinkConfigError(
                f"{table}.t: {f.t:g} s is after the mission's end (max_time {max_time:g} s)"
            )
        if isinstance(f, KillFault):
            if f.kill != "router" and f.kill not in nodes:
                raise LinkConfigError(
                    f"{table}.kill: no node {f.kill!r} (nodes: router, {', '.join(nodes)})"
                )
        else:
            bad = [u for u in f.partition if u not in uavs]
            if bad:
                raise LinkConfigError(f"{table}.partition: no UAV {bad[0]!r}")
            if f.until > max_time:
                raise LinkConfigError(
                    f"{table}.until: {f.until:g} s is after the mission's end "
                    f"(max_time {max_time:g} s)"
                )
