"""The points of a sweep as they are traced: continuation segments, gaps, law switches.

A :class:`Segment` is a run of points in one direction with its special points indexed
locally; the :class:`Trace` appends segments (re-basing their arc lengths and the indices of
their special points) and holds what the tracer learns besides the points: the bridged gaps,
the law switches and the failed attempts.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hbtool.solvers.continuation import SpecialPoint


@dataclass(frozen=True, eq=False)
class Segment:
    """A run of sweep points in tracing order.

    Attributes
    ----------
    rpm, stable, max_multiplier, residual, arc, width : ndarray, shape (m,)
        Engine speed [r/min], stability, largest multiplier modulus, scaled residual,
        arc length (scaled), softplus width of the contact laws [m] (0: exact).
    coefficients : ndarray, shape (m, n, 2H+1)
    message : str
        How the segment was made and why it ended.
    specials : tuple of SpecialPoint
        With indices local to the segment (the point before the special one).
    arc0 : float
        The arc length that the trace's last held arc length maps to (the first point's,
        or the dropped point's before it).
    """

    rpm: np.ndarray
    coefficients: np.ndarray
    stable: np.ndarray
    max_multiplier: np.ndarray
    residual: np.ndarray
    arc: np.ndarray
    width: np.ndarray
    message: str
    specials: tuple[SpecialPoint, ...] = ()
    arc0: float | None = None

    @classmethod
    def from_branch(cls, br, width: float, message: str) -> Segment:
        """The points of an HB branch (:class:`hbtool.solvers.hb.continuation.HBBranch`)."""
        fl = [f.max_multiplier if f is not None else np.nan for f in br.floquet]
        return cls.of(
            br.lam,
            br.coefficients,
            br.stable,
            fl,
            br.result.residual_norm,
            br.result.arclength,
            width,
            message,
            tuple(br.special_points),
        )

    @classmethod
    def of(cls, rpm, coef, stable, maxmu, res, arc, width, message, specials=()) -> Segment:
        """A segment from array-likes (``width`` a scalar or per point)."""
        rpm = np.asarray(rpm, float)
        return cls(
            rpm,
            np.asarray(coef, float),
            np.asarray(stable, bool),
            np.asarray(maxmu, float),
            np.asarray(res, float),
            np.asarray(arc, float),
            np.broadcast_to(np.asarray(width, float), rpm.shape).copy(),
            message,
            tuple(specials),
        )

    def __len__(self) -> int:
        return int(self.rpm.size)

    def sliced(self, k: int) -> Segment:
        """Without its first ``k`` points (the arc origin stays the first point's)."""
        if k == 0:
            return self
        return replace(
            self,
            rpm=self.rpm[k:],
            coefficients=self.coefficients[k:],
            stable=self.stable[k:],
            max_multiplier=self.max_multiplier[k:],
            residual=self.residual[k:],
            arc=self.arc[k:],
            width=self.width[k:],
            specials=tuple(replace(p, index=p.index - k) for p in self.specials),
            arc0=self.origin,
        )

    def head(self, m: int) -> Segment:
        """Its first ``m`` points, with the special points between them."""
        return replace(
            self,
            rpm=self.rpm[:m],
            coefficients=self.coefficients[:m],
            stable=self.stable[:m],
            max_multiplier=self.max_multiplier[:m],
            residual=self.residual[:m],
            arc=self.arc[:m],
            width=self.width[:m],
            specials=tuple(p for p in self.specials if p.index < m - 1),
        )

    def reversed(self, message: str | None = None) -> Segment:
        """In the opposite direction (arc lengths negated, special-point indices mirrored)."""
        m, rev = len(self), slice(None, None, -1)
        return replace(
            self,
            rpm=self.rpm[rev],
            coefficients=self.coefficients[rev],
            stable=self.stable[rev],
            max_multiplier=self.max_multiplier[rev],
            residual=self.residual[rev],
            arc=-self.arc[rev],
            width=self.width[rev],
            message=self.message if message is None else message,
            specials=tuple(replace(p, index=m - 2 - p.index) for p in self.specials),
            arc0=None,
        )

    @property
    def origin(self) -> float:
        """The arc length placed at the end of the trace it is appended to."""
        return float(self.arc0) if self.arc0 is not None else (float(self.arc[0]) if len(self) else 0.0)


@dataclass
class Trace:
    """The sweep's points by segment, in tracing order, and what the tracer recorded.

    Attributes
    ----------
    segments : list of Segment
        With global arc lengths.
    specials : list of SpecialPoint
        With global point indices.
    gaps : list of (float, float)
        Speed ranges bridged by direct solves [r/min].
    law_switches : list of dict
    failed : list of dict
        Attempts that did not converge (``rpm``, ``what``, ``status``): the sweep stores
        only converged points and says here where it failed.
    harmonics_checks : list of dict
        The checks of H along the sweep (``SweepOptions.harmonics_min``): ``rpm``, ``from``,
        ``to`` (the H traced on), and per level compared its ``change``.
    """

    segments: list[Segment] = field(default_factory=list)
    specials: list[SpecialPoint] = field(default_factory=list)
    gaps: list[tuple[float, float]] = field(default_factory=list)
    law_switches: list[dict[str, Any]] = field(default_factory=list)
    failed: list[dict[str, Any]] = field(default_factory=list)
    harmonics_checks: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_points(self) -> int:
        """Points held."""
        return sum(len(s) for s in self.segments)

    @property
    def last_rpm(self) -> float | None:
        """Speed of the last point held (None when empty)."""
        held = [s for s in self.segments if len(s)]
        return float(held[-1].rpm[-1]) if held else None

    def add(self, seg: Segment, skip_repeat: bool = False) -> None:
        """Append a segment: arc lengths on from the last one held, special points re-indexed.
        ``skip_repeat`` drops its first point when it repeats the speed of the last point held
        (a segment that starts where the previous one switched contact law: that speed is then
        held once, on the law it was reached with)."""
        last = self.last_rpm
        if skip_repeat and last is not None and len(seg) > 1 and abs(seg.rpm[0] - last) <= 1e-9 * abs(seg.rpm[0]):
            seg = seg.sliced(1)
        n_before = self.n_points
        off = float(self.segments[-1].arc[-1]) if self.segments else 0.0  # segments held are never empty
        placed = replace(seg, arc=seg.arc - seg.origin + off, specials=(), arc0=None)
        if len(placed):
            self.segments.append(placed)
        self.specials.extend(replace(p, index=max(n_before + p.index, 0)) for p in seg.specials)

    def add_branch(self, br, width: float, message: str, reverse: bool = False, skip_first: bool = False) -> None:
        """Append an HB branch, in the sweep's direction (``reverse`` for a branch traced
        against it; ``skip_first`` then drops its first point, one already held)."""
        seg = Segment.from_branch(br, width, message)
        if reverse:
            seg = seg.reversed().sliced(1 if skip_first else 0)
            self.add(seg)
        else:
            self.add(seg, skip_repeat=True)

    def extend(self, other: Trace, reverse: bool = False, skip_first: bool = False) -> None:
        """Append every segment of another trace (reversed: last segment first, each reversed),
        with its gaps, law switches and failures; ``skip_first`` drops its first point."""
        segs = [s.reversed() for s in reversed(other.segments)] if reverse else list(other.segments)
        specials = other.specials
        if reverse:
            n = other.n_points
            specials = [replace(p, index=n - 2 - p.index) for p in other.specials]
        n_before = self.n_points
        k = 1 if skip_first else 0
        for i, s in enumerate(segs):
            # a dropped first point keeps its arc length as the origin: the arc runs on over it
            self.add(replace(s.sliced(k if i == 0 else 0), specials=()))
        self.specials.extend(replace(p, index=max(n_before + p.index - k, 0)) for p in specials)
        self.gaps.extend(other.gaps)
        self.law_switches.extend(other.law_switches)
        self.failed.extend(other.failed)
        self.harmonics_checks.extend(other.harmonics_checks)

    def concatenated(self) -> dict[str, np.ndarray]:
        """Per-point arrays over all segments (coefficients zero-padded to the largest H), and
        the segment number of each point."""
        segs = [s for s in self.segments if len(s)]
        if not segs:
            return {}
        p_max = max(s.coefficients.shape[-1] for s in segs)
        pad = [np.pad(s.coefficients, ((0, 0), (0, 0), (0, p_max - s.coefficients.shape[-1]))) for s in segs]
        hs = [np.full(len(s), (s.coefficients.shape[-1] - 1) // 2, np.int32) for s in segs]
        out = {
            name: np.concatenate([getattr(s, name) for s in segs])
            for name in ("rpm", "stable", "max_multiplier", "residual", "arc", "width")
        }
        out.update(
            coefficients=np.concatenate(pad),
            harmonics=np.concatenate(hs),
            segment=np.concatenate([np.full(len(s), i, np.int32) for i, s in enumerate(segs)]),
        )
        return out

    @property
    def messages(self) -> list[str]:
        """The message of every segment."""
        return [s.message for s in self.segments]
