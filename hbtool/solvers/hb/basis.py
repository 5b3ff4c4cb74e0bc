"""Real Fourier basis of harmonic balance: coefficient layout, transforms, sampling rule.

A periodic signal of fundamental angular frequency ``Omega`` is represented by the real
coefficient vector

    c = [a_0, a_1, b_1, a_2, b_2, ..., a_H, b_H]          (length P = 2H + 1)

    x(t) = a_0 + sum_{k=1..H} a_k cos(k Omega t) + b_k sin(k Omega t).

Transforms between coefficients and N equidistant samples over one period,
tau_j = 2 pi j / N, use ``scipy.fft.irfft`` / ``scipy.fft.rfft``; they are exact (the
discrete orthogonality of the trigonometric system) as long as N >= 2H + 1.

For a subharmonic response of order ``nu`` the fundamental is Omega = omega / nu, omega the
excitation frequency; excitation harmonic k then sits at basis harmonic k nu.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
from numpy.typing import ArrayLike, NDArray

from hbtool.exceptions import ModelError

#: Samples per harmonic used for laws without a polynomial degree (nonsmooth laws).
NONSMOOTH_SAMPLES_PER_HARMONIC = 16
#: Smallest N accepted for a nonsmooth law, in multiples of H (plus one).
NONSMOOTH_MIN_FACTOR = 4


def n_coefficients(h: int) -> int:
    """P = 2H + 1 real coefficients per signal.

    Examples
    --------
    >>> from hbtool.solvers.hb.basis import n_coefficients
    >>> n_coefficients(3)
    7
    """
    return 2 * h + 1


def minimum_samples(h: int, degrees: Iterable[int | None]) -> int:
    """Smallest admissible number of AFT samples for harmonics ``h`` and element laws.

    Parameters
    ----------
    h : int
        Highest retained harmonic H.
    degrees : iterable of int or None
        Polynomial degree m of each element law (``None``: not polynomial).

    Returns
    -------
    int
        ``(m_max + 1) H + 1`` for polynomial laws (the anti-aliasing bound: the force has
        harmonics up to m H, and aliases fold onto retained harmonics unless
        N - m H > H); ``4H + 1`` for any non-polynomial law (a floor, not an accuracy
        guarantee); ``2H + 1`` without elements (exact transforms).

    Examples
    --------
    >>> from hbtool.solvers.hb.basis import minimum_samples
    >>> minimum_samples(3, [3]), minimum_samples(3, [None]), minimum_samples(3, [])
    (13, 13, 7)
    """
    degs = list(degrees)
    n = 2 * h + 1
    for m in degs:
        n = max(n, (NONSMOOTH_MIN_FACTOR * h + 1) if m is None else ((max(int(m), 1) + 1) * h + 1))
    return n


def default_samples(h: int, degrees: Iterable[int | None]) -> int:
    """Default number of AFT samples (the documented sampling rule).

    Polynomial laws only: the anti-aliasing bound :func:`minimum_samples`, rounded up to a
    fast FFT length, so the AFT is exact. Any non-polynomial (nonsmooth) law: the next power
    of two >= 16 H (and >= 64), because the Fourier coefficients of a kinked or switching
    force decay only algebraically and aliasing must be pushed far above H.

    Examples
    --------
    >>> from hbtool.solvers.hb.basis import default_samples
    >>> default_samples(3, [3]), default_samples(3, [None]), default_samples(8, [None])
    (15, 64, 128)
    """
    degs = list(degrees)
    if any(m is None for m in degs):
        return max(64, 1 << int(np.ceil(np.log2(NONSMOOTH_SAMPLES_PER_HARMONIC * h))))
    return int(scipy.fft.next_fast_len(minimum_samples(h, degs), real=True))


@dataclass(frozen=True, eq=False)
class HarmonicBasis:
    """Truncated real Fourier basis with N time samples.

    Parameters
    ----------
    harmonics : int
        H >= 1, highest harmonic of the fundamental.
    samples : int
        N >= 2H + 1 time samples per fundamental period.

    Attributes
    ----------
    n_coef : int
        P = 2H + 1.
    harmonic : ndarray of int, shape (P,)
        Harmonic number of each coefficient (0, 1, 1, 2, 2, ...).
    is_sin : ndarray of bool, shape (P,)
        True for the sine coefficients.

    Examples
    --------
    >>> import numpy as np
    >>> from hbtool.solvers.hb.basis import HarmonicBasis
    >>> basis = HarmonicBasis(harmonics=1, samples=4)
    >>> basis.n_coef, basis.harmonic.tolist(), basis.is_sin.tolist()
    (3, [0, 1, 1], [False, False, True])
    >>> c = [1.0, 2.0, 3.0]                       # x = 1 + 2 cos(tau) + 3 sin(tau)
    >>> x = basis.synthesize(c)                   # at tau = 0, pi/2, pi, 3 pi/2
    >>> np.round(x, 12).tolist()
    [3.0, 4.0, -1.0, -2.0]
    >>> np.round(basis.analyze(x), 12).tolist()
    [1.0, 2.0, 3.0]
    >>> basis.to_complex(c).tolist()
    [(1+0j), (2-3j)]
    >>> basis.derivative(c, omega=2.0).tolist()   # x' = 6 cos(2 t) - 4 sin(2 t)
    [0.0, 6.0, -4.0]
    >>> bool(np.allclose(basis.derivative_matrix(2.0) @ c, basis.derivative(c, 2.0)))
    True
    >>> np.round(basis.times(omega=1.0), 4).tolist()
    [0.0, 1.5708, 3.1416, 4.7124]
    >>> bool(np.allclose(basis.product_matrix(np.full(4, 3.0)), 3.0 * np.eye(3)))
    True
    """

    harmonics: int
    samples: int
    n_coef: int = field(init=False)
    harmonic: NDArray[np.int64] = field(init=False, repr=False)
    is_sin: NDArray[np.bool_] = field(init=False, repr=False)
    _diff_idx: NDArray[np.int64] | None = field(init=False, repr=False)
    _diff_idx_sum: NDArray[np.int64] | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        h, n = self.harmonics, self.samples
        if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
            raise ModelError(f"harmonics H must be an integer >= 1, got {h!r}")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2 * h + 1:
            raise ModelError(f"time samples N must be an integer >= 2H+1 = {2 * h + 1}, got {n!r}")
        object.__setattr__(self, "harmonics", int(h))
        object.__setattr__(self, "samples", int(n))
        p = 2 * h + 1
        k = np.zeros(p, dtype=np.int64)
        k[1::2] = np.arange(1, h + 1)
        k[2::2] = np.arange(1, h + 1)
        s = np.zeros(p, dtype=bool)
        s[2::2] = True
        object.__setattr__(self, "n_coef", p)
        object.__setattr__(self, "harmonic", k)
        object.__setattr__(self, "is_sin", s)
        # DFT indices (mod N) of h_l - h_m and h_l + h_m for the AFT Jacobian: P x P tables,
        # built on the first product_matrix call (a matrix-free solve at many harmonics never
        # needs them: 2 x 75 MB at H = 1536)
        object.__setattr__(self, "_diff_idx", None)
        object.__setattr__(self, "_diff_idx_sum", None)

    # ------------------------------------------------------------------ transforms
    def to_complex(self, c: ArrayLike) -> NDArray[np.complex128]:
        """One-sided complex amplitudes X_k = a_k - i b_k (X_0 = a_0), shape (..., H+1)."""
        c = np.asarray(c, dtype=float)
        out = np.empty(c.shape[:-1] + (self.harmonics + 1,), dtype=complex)
        out[..., 0] = c[..., 0]
        out[..., 1:] = c[..., 1::2] - 1j * c[..., 2::2]
        return out

    def from_complex(self, x: ArrayLike) -> NDArray[np.float64]:
        """Inverse of :meth:`to_complex`, shape (..., P)."""
        x = np.asarray(x)
        out = np.empty(x.shape[:-1] + (self.n_coef,))
        out[..., 0] = x[..., 0].real
        out[..., 1::2] = x[..., 1:].real
        out[..., 2::2] = -x[..., 1:].imag
        return out

    def synthesize(self, c: ArrayLike, samples: int | None = None) -> NDArray[np.float64]:
        """Time samples x(tau_j), j = 0..N-1, of coefficients ``c`` of shape (..., P).

        ``samples`` overrides N (any N >= 2H + 1; used for post-processing).
        """
        n = self.samples if samples is None else int(samples)
        if n < self.n_coef:
            raise ModelError(f"synthesis needs at least 2H+1 = {self.n_coef} samples, got {n}")
        x = self.to_complex(c)
        spec = np.zeros(x.shape[:-1] + (n // 2 + 1,), dtype=complex)
        spec[..., 0] = n * x[..., 0]
        spec[..., 1 : self.harmonics + 1] = 0.5 * n * x[..., 1:]
        return scipy.fft.irfft(spec, n=n, axis=-1)

    def analyze(self, x: ArrayLike) -> NDArray[np.float64]:
        """Coefficients (..., P) of the samples ``x`` (..., N), truncated to H."""
        x = np.asarray(x, dtype=float)
        n = x.shape[-1]
        y = scipy.fft.rfft(x, axis=-1)[..., : self.harmonics + 1] / n
        out = np.empty(x.shape[:-1] + (self.n_coef,))
        out[..., 0] = y[..., 0].real
        out[..., 1::2] = 2.0 * y[..., 1:].real
        out[..., 2::2] = -2.0 * y[..., 1:].imag
        return out

    def derivative(self, c: ArrayLike, omega: float, order: int = 1) -> NDArray[np.float64]:
        """Coefficients of the ``order``-th time derivative at fundamental ``omega`` [rad/s]."""
        c = np.array(c, dtype=float)
        for _ in range(order):
            w = omega * np.arange(1, self.harmonics + 1)
            a = c[..., 1::2].copy()
            c[..., 0] = 0.0
            c[..., 1::2] = w * c[..., 2::2]
            c[..., 2::2] = -w * a
        return c

    def derivative_matrix(self, omega: float = 1.0) -> NDArray[np.float64]:
        """D (P x P) with derivative(c) = D @ c."""
        d = np.zeros((self.n_coef, self.n_coef))
        k = np.arange(1, self.harmonics + 1)
        d[2 * k - 1, 2 * k] = omega * k
        d[2 * k, 2 * k - 1] = -omega * k
        return d

    def times(self, omega: float, samples: int | None = None) -> NDArray[np.float64]:
        """Sample instants t_j = 2 pi j / (N omega) [s] over one fundamental period."""
        n = self.samples if samples is None else int(samples)
        return 2.0 * np.pi * np.arange(n) / (n * omega)

    # ------------------------------------------------------------------ AFT Jacobian
    def product_matrix(self, g: ArrayLike) -> NDArray[np.float64]:
        """Matrix of c -> analyze(g * synthesize(c)) for sampled weights ``g``.

        This is the AFT Jacobian of a scalar law with sampled derivative g(tau_j): entry
        (l, m) is (1/N) sum_j psi_l(tau_j) g_j phi_m(tau_j), which by the product formulas of
        cos/sin equals a combination of the DFT of g at h_l - h_m and h_l + h_m (mod N).
        Built from one FFT of g and index gathers, O(N log N + P^2).

        Parameters
        ----------
        g : array_like, shape (..., N)

        Returns
        -------
        ndarray, shape (..., P, P)
        """
        g = np.asarray(g, dtype=float)
        n = g.shape[-1]
        if n != self.samples:
            raise ModelError(f"product_matrix needs {self.samples} samples, got {n}")
        gh = scipy.fft.fft(g, axis=-1) / n
        h = self.harmonics
        lead = g.shape[:-1]
        # C_k = Re ghat_k = (1/N) sum g cos(k tau), S_k = -Im ghat_k = (1/N) sum g sin(k tau)
        if self._diff_idx_sum is None:
            # _diff_idx_sum last: a reader that sees it set sees both tables
            k = self.harmonic
            object.__setattr__(self, "_diff_idx", np.mod(k[:, None] - k[None, :], n))
            object.__setattr__(self, "_diff_idx_sum", np.mod(k[:, None] + k[None, :], n))
        gd = gh[..., self._diff_idx[1::2, 1::2]]  # k = l - m, l, m = 1..H
        gs = gh[..., self._diff_idx_sum[1::2, 1::2]]  # k = l + m
        out = np.empty(lead + (self.n_coef, self.n_coef))
        out[..., 1::2, 1::2] = gd.real + gs.real
        out[..., 1::2, 2::2] = gd.imag - gs.imag
        out[..., 2::2, 1::2] = -gd.imag - gs.imag
        out[..., 2::2, 2::2] = gd.real - gs.real
        g1 = gh[..., 1 : h + 1]
        out[..., 0, 0] = gh[..., 0].real
        out[..., 0, 1::2] = g1.real
        out[..., 0, 2::2] = -g1.imag
        out[..., 1::2, 0] = 2.0 * g1.real
        out[..., 2::2, 0] = -2.0 * g1.imag
        return out
