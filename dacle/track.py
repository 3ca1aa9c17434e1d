"""One alarm as the tracker holds it: its looks, its fire-sensor component, its estimate (§4.2).

A :class:`Track` is what :class:`dacle.tracker.AlarmTracker` keeps per alarm. Its camera frames
are grouped into :class:`Look` s (one viewpoint's frames: one witness, one measure's worth of
information), its fire-sensor grid alarm is a replaced :class:`GridComponent`, and
:meth:`Track.refresh` recomputes the position and covariance (eqs. 9-10 over the looks and the
grid component) and the probability (eqs. 11-12 over the looks' votes). docs/dacle.md explains
the looks and the shared navigation error.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field

import numpy as np

from comets_core.messages import Alarm
from dacle import probability as prob
from dacle.fusion import inv3

__all__ = ["GridComponent", "Look", "Track"]


@dataclass
class Look:
    """One independent view of an alarm by one camera: the frames it groups and their votes."""

    direction: np.ndarray | None  # unit vector alarm → camera at the first frame
    t0: float
    n: int = 0  # frames (votes)
    llr_sum: float = 0.0
    m: int = 0  # measures fused
    Y: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # Σ C_m⁻¹
    y: np.ndarray = field(default_factory=lambda: np.zeros(3))  # Σ C_m⁻¹ x_m

    @property
    def llr(self) -> float:
        """The look's vote: the mean log-likelihood ratio of its frames (eqs. 11-12)."""
        return self.llr_sum / self.n if self.n else 0.0

    def information(self) -> tuple[np.ndarray, np.ndarray]:
        """The look's position information: its measures' mean, worth one measure (eqs. 9-10).

        The information-weighted mean position of the look's measures, with the *mean* of their
        information: frames of one viewpoint share their geolocation error, so a look adds one
        measure's worth, however many frames it holds.
        """
        if self.m == 0:
            return np.zeros((3, 3)), np.zeros(3)
        return self.Y / self.m, self.y / self.m

    def absorb(self, other: Look) -> None:
        self.n += other.n
        self.llr_sum += other.llr_sum
        self.m += other.m
        self.Y = self.Y + other.Y
        self.y = self.y + other.y


def _distinct_viewpoints(positive: list[tuple[str, Look]], min_angle: float) -> int:
    """Count ``(uav, look)`` pairs whose directions are ``min_angle`` rad apart per UAV.

    Greedy in the looks' order: a look is a new viewpoint when its direction is at least
    ``min_angle`` from every viewpoint of its UAV counted so far; a look without a direction
    (a view-less frame) counts once per UAV.
    """
    seen: dict[str, list[np.ndarray | None]] = {}
    cos_min = math.cos(min_angle)
    for uav, look in positive:
        kept = seen.setdefault(uav, [])
        d = look.direction
        if d is None:
            if not any(k is None for k in kept):
                kept.append(None)
            continue
        if all(k is None or float(d @ k) < cos_min for k in kept) or min_angle <= 0:
            kept.append(d)
    return sum(len(v) for v in seen.values())


@dataclass
class GridComponent:
    """The latest fire-sensor estimate ``[x, C, p]`` of a track (replaced, not fused)."""

    grid_id: int
    position: np.ndarray
    cov: np.ndarray
    p: float
    live: bool = True  # False once its region has left the grid's alarms
    source: str = "firesensor"  # "<uav>/firesensor"


@dataclass
class Track:
    """One alarm ``[x_a, C_a, p]`` (paper §4.2) and the evidence behind it."""

    id: int
    t: float
    grid: GridComponent | None = None
    looks: dict[str, list[Look]] = field(default_factory=dict)
    status: str = "tentative"
    n_measures: int = 0
    sources: set[str] = field(default_factory=set)
    merged_into: int | None = None
    reported: np.ndarray | None = None  # position of the last detected/relocated event
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cov: np.ndarray = field(default_factory=lambda: np.eye(3))
    p: float = 0.5
    shared_error: float = 0.0  # TrackerConfig.shared_error
    witness_unit: str = "vehicle"  # TrackerConfig.witness_unit
    witness_angle: float = 0.0  # TrackerConfig.look_min_angle: viewpoints this close are one

    def _camera_information(self) -> tuple[np.ndarray, np.ndarray]:
        """Information of the looks, per UAV with a shared error (eqs. 9-10 generalized).

        The looks of one UAV share its navigation error, which no per-frame covariance
        reveals. With a fraction ``ρ`` of a measure's covariance common to all of that UAV's
        ``n`` looks (equicorrelated errors), their combination has covariance
        ``ρ·C̄ + (1 - ρ)·(Σ Y_L)⁻¹`` (``C̄`` the covariance of one average look): one look gives
        exactly eq. 9-10, many looks no better than ``ρ·C̄``. UAVs are independent.
        """
        groups: dict[str, list[np.ndarray]] = {}
        for source, looks in self.looks.items():
            g = groups.setdefault(source.split("/", 1)[0], [np.zeros((3, 3)), np.zeros(3), 0])
            for look in looks:
                if look.m:
                    Yl, yl = look.information()
                    g[0] = g[0] + Yl
                    g[1] = g[1] + yl
                    g[2] += 1
        Y, y = np.zeros((3, 3)), np.zeros(3)
        rho = self.shared_error
        for Ys, ys, n in groups.values():
            if n == 0:
                continue
            if rho == 0.0 or n == 1:
                Y += Ys
                y += ys
                continue
            C_ind = inv3(Ys)
            x_u = C_ind @ ys
            Yu = inv3(rho * inv3(Ys / n) + (1.0 - rho) * C_ind)
            Y += Yu
            y += Yu @ x_u
        return Y, y

    def refresh(self) -> None:
        """Recompute ``x_a, C_a`` (eqs. 9-10 over grid + looks) and ``p`` (eqs. 11-12)."""
        Y, y = self._camera_information()
        lo = 0.0
        if self.grid is not None:
            Yg = inv3(self.grid.cov)
            Y += Yg
            y += Yg @ self.grid.position
            lo += prob.logodds(self.grid.p)
        self.cov = inv3(Y)
        self.position = self.cov @ y
        lo += sum(look.llr for looks in self.looks.values() for look in looks)
        self.p = float(prob.from_logodds(lo))

    def witnesses(
        self,
        cameras: Mapping[str, Collection[str]] | None = None,
        fleet: Collection[str] | None = None,
        veto: float = 1.0,
    ) -> int:
        """Independent positive witnesses for confirmation (docs/dacle.md, "Witnesses").

        ``witness_unit = "vehicle"`` (default): the vehicles with a positive look or a positive
        grid component: two cameras, or two viewpoints, of one vehicle share its navigation and
        timing errors, so one vehicle is one witness. When the ``fleet`` (the vehicles heard
        from) is a single vehicle, its viewpoints ``witness_angle`` or more apart count instead,
        so a lone camera vehicle can still confirm (the paper's single-UAV perception).
        ``"viewpoint"``: per vehicle, its viewpoints, plus a positive grid component.
        ``"look"``: every positive look and the grid. (Eq. 11 itself still fuses every camera
        as the paper's independent measures.)

        ``cameras`` (vehicle -> its cameras that stream, :meth:`AlarmTracker.cameras`): a
        positive look of one camera counts only when each other camera of its vehicle looked
        from there too (a look within ``witness_angle``) without a confident miss (a look whose
        vote is below ``-veto``). A fire shows in infrared and in visible light; a sun-heated
        rock only in one, a red truck only in the other: the vehicle's other camera is its own
        second opinion. A camera that could hardly have seen the alarm (a small fire far
        away: a weak miss) does not veto.
        """
        grid_positive = self.grid is not None and self.grid.p > 0.5
        positive = [
            (source.split("/", 1)[0], look)
            for source, looks in self.looks.items()
            for look in looks
            if look.llr > 0
        ]
        if cameras is not None:
            positive = [
                (uav, look) for uav, look in positive if self._agreed(uav, look, cameras, veto)
            ]
        if self.witness_unit == "look":
            return len(positive) + int(grid_positive)
        if self.witness_unit == "vehicle" and (fleet is None or len(fleet) > 1):
            who = {uav for uav, _ in positive}
            if grid_positive:
                who.add(self.grid.source.split("/", 1)[0])
            return len(who)
        return _distinct_viewpoints(positive, self.witness_angle) + int(grid_positive)

    def _agreed(
        self, uav: str, look: Look, cameras: Mapping[str, Collection[str]], veto: float
    ) -> bool:
        """Whether every other camera of ``uav`` looked near ``look``'s direction without a
        confident miss (:meth:`witnesses`)."""
        cos_min = math.cos(self.witness_angle)
        for cam in cameras.get(uav, ()):
            theirs = self.looks.get(f"{uav}/{cam}", [])
            if any(o is look for o in theirs):
                continue
            near = [
                o.llr
                for o in theirs
                if o.direction is None
                or look.direction is None
                or float(o.direction @ look.direction) >= cos_min
            ]
            if not near or max(near) < -veto:
                return False
        return True

    @property
    def active(self) -> bool:
        return self.status not in ("discarded", "merged")

    def to_alarm(self) -> Alarm:
        return Alarm(
            id=self.id,
            t=self.t,
            position=self.position.copy(),
            cov=self.cov.copy(),
            p=min(max(self.p, 0.0), 1.0),
            status=self.status,
            sources=tuple(sorted(self.sources)),
            n_measures=self.n_measures,
            merged_into=self.merged_into,
        )
