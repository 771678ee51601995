"""A GP tabulated on a grid: the Monte-Carlo plant's mean and variance at the cost of an interpolation.

The plant HV of the Monte Carlo evaluates its GP at one new state per rollout
and step.  For the exact GP that is a kernel row and a triangular solve with
all ``m`` training points (``O(m^2)``, about 2 000 points here); the GP's input
is two velocities, so the mean and the latent variance are tabulated once on a
regular grid covering the support points plus ``margin`` lengthscales (beyond
which the GP is its prior to ``exp(-margin^2 / 2)``) and interpolated by
bicubic splines (:class:`scipy.interpolate.RectBivariateSpline`, interpolating).
States off the grid get the prior (to the bound :func:`tabulate` states), so the
table is all a Monte-Carlo worker keeps of a plant: memory and cost per step do
not grow with the GP's training set.  :func:`tabulate` measures the
interpolation error against the exact GP at probe states and returns it with
the table; ``plant_models`` writes it to ``models/plants/summary.json``.
"""

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RectBivariateSpline
from scipy.linalg import solve_triangular
from scipy.spatial import cKDTree

PRIOR_BEYOND = 8.0   # lengthscales from the nearest support point beyond which the GP is its prior


@dataclass(frozen=True)
class GridError:
    """Largest errors of the interpolated mean (m/s) and latent variance (m^2/s^2) at the probe states.

    ``offgrid_mean_bound`` and ``offgrid_var_bound`` bound the error of the prior
    off the grid (``sigma_f^2 e^{-margin^2/2} sum|w|`` and
    ``m sigma_f^4 e^{-margin^2} / sigma^2``; 0 when the exact GP predicts there);
    ``table_bytes`` is what the grid holds in memory.
    """

    spacing: float
    points: int
    mean_max_abs: float
    var_max_abs: float
    probes: int
    offgrid_mean_bound: float = 0.0
    offgrid_var_bound: float = 0.0
    table_bytes: int = 0

    def to_dict(self):
        return dict(self.__dict__)


def off_grid(a, lo, hi):
    """Whether each state (row of ``a``) lies off the grid of bounds ``lo`` and ``hi``: one grid's (shape (2,)) or,
    for a batch of several drivers' grids, one pair per state (shape (n, 2))."""
    return ~((a >= lo) & (a <= hi)).all(axis=1)


def with_prior(mean, var, out, prior_mean, prior_var, noise=None):
    """A table's interpolated ``(mean, var)`` with the GP's prior at the states ``out`` (off its grid) and the
    noise variance ``noise`` added (``None``: the latent variance).

    The prior and the noise are one GP's (floats) or one per state (a batch of several drivers' tables,
    :class:`pipeline.montecarlo.mixed.MixedGP`): either way each state gets its own GP's numbers.
    """
    if out.any():
        mean, var = np.where(out, prior_mean, mean), np.where(out, prior_var, var)
    return mean, (var if noise is None else var + noise)


class GriddedGP:
    """The mean and latent variance of a GP interpolated on the grid ``(gx, gy)``; its prior off the grid.

    A grid made by :func:`tabulate` covers the GP's support points widened by
    ``margin`` lengthscales, so a state off the grid is farther than ``margin``
    lengthscales from every support point: with ``margin >= PRIOR_BEYOND`` the GP
    there is its prior (mean ``mean_constant``, variance ``prior_var``) to
    ``exp(-margin^2 / 2)`` of the kernel (:attr:`GridError.offgrid_mean_bound`), and
    the table alone predicts everywhere: the plant holds no ``N x N`` factor and a
    step costs the same at any N.  With a narrower grid pass ``gp``: off the grid it
    is then predicted exactly.

    Parameters
    ----------
    gx, gy : ndarray
        Grid lines of the two inputs (increasing).
    mean, var : ndarray (len(gx), len(gy))
        The GP's mean and latent variance at the grid points.
    mean_constant, prior_var, noise : float
        The GP's prior mean and latent prior variance (outputscale + jitter), and its noise variance.
    margin : float
        Lengthscales of grid beyond the support points.
    gp : PortableGP, optional
        Exact prediction off the grid (needed when ``margin < PRIOR_BEYOND``).
    """

    def __init__(self, gx, gy, mean, var, mean_constant, prior_var, noise, margin, gp=None):
        self.gx, self.gy = np.asarray(gx, dtype=float), np.asarray(gy, dtype=float)
        self.table = (np.asarray(mean, dtype=float), np.asarray(var, dtype=float))
        self._mean = RectBivariateSpline(self.gx, self.gy, self.table[0], kx=3, ky=3, s=0)
        self._var = RectBivariateSpline(self.gx, self.gy, self.table[1], kx=3, ky=3, s=0)
        self.mean_constant, self.prior_var, self.noise = float(mean_constant), float(prior_var), float(noise)
        self.margin = float(margin)
        if gp is None and self.margin < PRIOR_BEYOND:
            raise ValueError(f"a grid of margin {self.margin:g} < {PRIOR_BEYOND:g} lengthscales needs the exact GP "
                             "off the grid (pass gp)")
        self.gp = gp
        self.bounds = (np.array([self.gx[0], self.gy[0]]), np.array([self.gx[-1], self.gy[-1]]))

    @property
    def nbytes(self):
        """Bytes the table and its two splines hold (what a Monte-Carlo worker keeps per plant)."""
        coefs = sum(sp.get_coeffs().nbytes + sum(k.nbytes for k in sp.get_knots()) for sp in (self._mean, self._var))
        return int(sum(t.nbytes for t in self.table) + coefs + self.gx.nbytes + self.gy.nbytes)

    def interpolate(self, x, y):
        """The table's mean and latent variance (clipped at 0) at the states ``(x[i], y[i])``, on the grid or not.

        Each state is interpolated on its own (:meth:`scipy.interpolate.RectBivariateSpline.ev`), so a state's
        numbers do not depend on the others; :meth:`predict` adds the prior (or the GP) off the grid.
        """
        return self._mean.ev(x, y), np.maximum(self._var.ev(x, y), 0.0)

    def predict(self, a, include_noise=False, rowwise=False):
        """Mean and latent variance (plus the noise with ``include_noise``), as :meth:`PortableGP.predict`.

        Each point of the table is interpolated on its own; ``rowwise`` is passed to the GP off the grid.
        """
        a = np.atleast_2d(np.asarray(a, dtype=float))
        mean, var = self.interpolate(a[:, 0], a[:, 1])
        out = off_grid(a, *self.bounds)
        if self.gp is None:
            return with_prior(mean, var, out, self.mean_constant, self.prior_var, self.noise if include_noise else None)
        if out.any():
            mean[out], var[out] = self.gp.predict(a[out], rowwise=rowwise)
        return mean, (var + self.noise if include_noise else var)

    def mean(self, a):
        return self.predict(a)[0]

    def save(self, path):
        """Write the grid, its table and the GP's prior (``.npz``); :meth:`load` reads it back."""
        with open(path, "wb") as f:
            np.savez(f, gx=self.gx, gy=self.gy, mean=self.table[0], var=self.table[1],
                     prior=np.array([self.mean_constant, self.prior_var, self.noise, self.margin]))

    @classmethod
    def load(cls, path, gp=None):
        """The grid saved at ``path``; ``gp`` (exact prediction off the grid) only for a narrow grid."""
        with np.load(path) as z:
            c, v, noise, margin = z["prior"]
            return cls(z["gx"], z["gy"], z["mean"], z["var"], c, v, noise, margin, gp=gp)

    @staticmethod
    def needs_gp(path):
        """Whether the grid at ``path`` is narrower than ``PRIOR_BEYOND`` (off the grid, the exact GP)."""
        with np.load(path) as z:
            return bool(z["prior"][3] < PRIOR_BEYOND)


def probe_states(gp, n_random=2000, jitter=0.3, margin=3.0, seed=0):
    """States where an approximation of ``gp`` is checked: every support point moved by ``jitter`` (m/s,
    normal) and ``n_random`` uniform states in the support's bounding box widened by ``margin``."""
    rng = np.random.default_rng(seed)
    Z = np.asarray(gp.Z, dtype=float)
    lo, hi = Z.min(axis=0) - margin, Z.max(axis=0) + margin
    return np.vstack([Z + jitter * rng.standard_normal(Z.shape), rng.uniform(lo, hi, (n_random, Z.shape[1]))])


#: bytes of the ``rows x m`` blocks of one variance solve on the grid (the kernel rows and their solve)
BLOCK_BYTES = 64 * 2 ** 20


def separable_factors(gp, gx, gy):
    """``(A, B)``: the SE kernel of eq. (5) between grid lines and support points, one input at a time:
    ``k((gx[i], gy[j]), z) = outputscale * A[i, z] * B[j, z]`` (the squared exponential of a sum is the product
    of the squared exponentials), so a whole grid's kernel rows cost ``len(gx) + len(gy)`` exponentials a support
    point, not ``len(gx) * len(gy)``."""
    Z, ls = np.asarray(gp.Z, dtype=float), np.broadcast_to(np.asarray(gp.lengthscale, dtype=float), (2,))
    A = np.exp(-0.5 * ((gx[:, None] - Z[None, :, 0]) / ls[0]) ** 2)
    B = np.exp(-0.5 * ((gy[:, None] - Z[None, :, 1]) / ls[1]) ** 2)
    return A, B


#: relative singular-value cut of the grid factors' low-rank forms (:func:`low_rank`)
RANK_CUT = 1e-14
#: bytes of :func:`separable_variance`'s two ``n x r_A r_B`` arrays above which a table is made by the solve per point
SEPARABLE_BYTES = 4 * BLOCK_BYTES


def low_rank(M, cut=RANK_CUT):
    """``(P, Q)`` with ``M ~ P Q``: the singular value decomposition of ``M`` cut at ``cut`` times its largest
    singular value (``P = U S``, ``Q = V'``; rank ``r``: ``P`` is ``(rows, r)``, ``Q`` is ``(r, columns)``)."""
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    r = max(1, int(np.count_nonzero(s > cut * s[0])))
    return U[:, :r] * s[:r], Vt[:r]


def separable_forms(gp, A, B, points, rows):
    """The low-rank forms of ``A`` and ``B`` for :func:`separable_variance`, or ``None`` where the solve per point
    is the way: for a GP without a factor ``L`` (the sparse variants), where the two ``n x r_A r_B`` arrays would
    exceed :data:`SEPARABLE_BYTES`, or where the multiply-adds (the triangular solve, the ``rows`` grid rows'
    combinations, their Gram matrices and quadratic forms) are not fewer than ``n^2 / 2`` for each of ``points``."""
    if gp.L is None:
        return None
    forms = low_rank(A), low_rank(B)
    n, ra, rb, columns = len(gp.Z), len(forms[0][1]), len(forms[1][1]), len(B)
    cost = n * n * ra * rb / 2 + rows * rb * (n * (ra + rb) + columns * rb)
    return forms if 16 * n * ra * rb <= SEPARABLE_BYTES and cost < points * n * n / 2 else None


def separable_variance(gp, forms, rows, block_bytes=None):
    """The latent variance of the exact GP ``gp`` (factor ``L``) at the grid points ``(gx[i], gy[j])`` of the grid
    rows ``i`` in ``rows``, every column ``j``: an array ``(len(rows), len(gy))``.

    ``forms`` are ``(P_A, Q_A), (P_B, Q_B)``, the low-rank forms (:func:`low_rank`) of the factors ``A`` and ``B``
    of :func:`separable_factors`.  A grid point's kernel row is ``outputscale * A[i] * B[j]``.  As functions of the
    grid line, the rows of ``A`` (and of ``B``) span few dimensions (Gaussians a fraction of a lengthscale apart), so
    every kernel row is a combination of the ``r_A r_B`` vectors ``Q_A[a] * Q_B[b]``, and ``L^-1`` is applied to
    those once (one triangular solve of ``n^2 r_A r_B / 2`` multiply-adds), not to each grid point (``n^2`` a
    point).  With ``X_a = L^-1 (Q_A[a] * Q_B)`` (``n x r_B``) and ``Z_i = sum_a P_A[i, a] X_a``,
    ``L^-1 k_ij = outputscale * Z_i P_B[j]'``, so ``k' K^-1 k = outputscale^2 P_B[j] (Z_i' Z_i) P_B[j]'``: per grid
    row one combination and one ``r_B x r_B`` Gram matrix, in blocks of rows of at most ``block_bytes``
    (:data:`BLOCK_BYTES`).

    The cut of the forms changes a kernel row by :data:`RANK_CUT` of the factor's norm.  On the 212 plant tables of
    the default and 100-driver sets the variance differs from the solve per point by 2e-13 (m/s)^2 at most
    (docs/benchmarks.md, "Measured once"), and :func:`tabulate` measures every table against the exact GP at its
    probe states.
    """
    (PA, QA), (PB, QB) = forms
    n, ra, rb = len(gp.Z), len(QA), len(QB)
    W = (QA[:, None, :] * QB[None, :, :]).reshape(ra * rb, n).T         # column (a, b): Q_A[a] * Q_B[b]
    X = solve_triangular(gp.L, W, lower=True, check_finite=False, overwrite_b=True)   # (n, r_A r_B)
    X = np.ascontiguousarray(X.reshape(n, ra, rb).transpose(1, 0, 2)).reshape(ra, n * rb)
    per_block = max(1, int((block_bytes or BLOCK_BYTES) // (8 * n * rb)))
    quad = np.empty((len(rows), len(PB)))
    for start in range(0, len(rows), per_block):
        block = rows[start:start + per_block]
        Zs = (PA[block] @ X).reshape(len(block), n, rb)                 # Z_i of each grid row of the block
        gram = np.matmul(Zs.transpose(0, 2, 1), Zs)                     # Z_i' Z_i
        quad[start:start + len(block)] = np.einsum("ijb,jb->ij", np.matmul(PB[None], gram), PB)
    return gp.outputscale + gp.jitter - gp.outputscale ** 2 * quad


def tabulate(gp, spacing=0.1, margin=8.0, chunk=None, probes=None):
    """Tabulate ``gp`` on a grid of ``spacing`` (m/s) over its support points widened by ``margin`` lengthscales.

    The mean on the whole grid is one matrix product, ``c + outputscale * (A * w) B'`` with the factors of
    :func:`separable_factors`.  The latent variance needs ``k' L^-T L^-1 k`` at every grid point near the support
    (an exact GP: ``L`` its factor; sparse: ``k' A k``).  An exact GP's comes from the factors' low-rank forms
    (:func:`separable_variance`) when that costs fewer operations than a solve per point and its arrays fit in
    :data:`SEPARABLE_BYTES` (:func:`separable_forms`); otherwise (and for the sparse variants) the kernel rows of ``chunk`` points at a time
    (by default as many as :data:`BLOCK_BYTES` holds) and one triangular solve (or product) per block.

    Returns
    -------
    GriddedGP
    GridError
        Measured at :func:`probe_states` (support points moved by a
        fraction of a lengthscale and uniform states in the box) unless ``probes`` is given.
    """
    Z = np.asarray(gp.Z, dtype=float)
    pad = margin * float(np.max(gp.lengthscale))
    lo, hi = Z.min(axis=0) - pad, Z.max(axis=0) + pad
    gx = lo[0] + spacing * np.arange(int(np.ceil((hi[0] - lo[0]) / spacing)) + 1)
    gy = lo[1] + spacing * np.arange(int(np.ceil((hi[1] - lo[1]) / spacing)) + 1)
    G = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    # grid points farther than PRIOR_BEYOND lengthscales from every support point are the prior to
    # exp(-PRIOR_BEYOND^2 / 2) = 1e-14 of the kernel: set, not computed
    near = np.flatnonzero(np.isfinite(cKDTree(Z / gp.lengthscale).query(
        G / gp.lengthscale, distance_upper_bound=PRIOR_BEYOND)[0]))
    A, B = separable_factors(gp, gx, gy)
    mean, var = np.full(len(G), gp.mean_constant), np.full(len(G), gp.outputscale + gp.jitter)
    mean[near] = (gp.mean_constant + gp.outputscale * ((A * gp.w) @ B.T)).ravel()[near]
    lines = np.unique(near // len(gy))   # the grid rows with a point near the support
    forms = separable_forms(gp, A, B, len(near), len(lines)) if chunk is None else None
    if forms is not None:
        table = np.maximum(separable_variance(gp, forms, lines), 0.0)
        var[near] = table.ravel()[np.searchsorted(lines, near // len(gy)) * len(gy) + near % len(gy)]
    else:
        rows = int(chunk) if chunk else max(256, BLOCK_BYTES // (16 * len(Z)))
        for i in range(0, len(near), rows):
            idx = near[i:i + rows]
            k = gp.outputscale * (A[idx // len(gy)] * B[idx % len(gy)])
            var[idx] = gp.variance_from_kernel(k)
    grid = GriddedGP(gx, gy, mean.reshape(len(gx), len(gy)), var.reshape(len(gx), len(gy)), gp.mean_constant,
                     gp.outputscale + gp.jitter, gp.noise, margin, gp=gp if margin < PRIOR_BEYOND else None)
    P = probe_states(gp, jitter=0.3 * float(np.min(gp.lengthscale))) if probes is None else probes
    m_ex, v_ex = gp.predict(P)
    m_gr, v_gr = grid.predict(P)
    far = 0.0 if grid.gp is not None else float(np.exp(-0.5 * margin**2))
    err = GridError(spacing=float(spacing), points=int(len(G)), mean_max_abs=float(np.abs(m_gr - m_ex).max()),
                    var_max_abs=float(np.abs(v_gr - v_ex).max()), probes=int(len(P)),
                    offgrid_mean_bound=float(gp.outputscale * far * np.abs(gp.w).sum()),
                    offgrid_var_bound=float(len(Z) * gp.outputscale**2 * far**2 / gp.noise), table_bytes=grid.nbytes)
    return grid, err


def tabulate_within(gp, spacing=0.1, margin=8.0, tolerance=None, halvings=2, probes=None):
    """:func:`tabulate` at ``spacing``, halved (at most ``halvings`` times) until the mean error is within ``tolerance``.

    A GP with a short lengthscale needs a finer grid than its neighbours (bicubic
    interpolation error falls as ``(spacing / lengthscale)^4``); ``tolerance`` (m/s,
    the largest error of the mean at the probe states) picks the spacing per GP.
    ``None`` keeps ``spacing``.  The returned :class:`GridError` holds the spacing used.

    Examples
    --------
    >>> import numpy as np
    >>> from pipeline.gp.portable import PortableGP
    >>> Z = np.array([[10.0, 10.0], [12.0, 11.0]])
    >>> K = np.exp(-0.5 * ((Z[:, None] - Z[None]) ** 2).sum(-1)) + 0.1 * np.eye(2)
    >>> gp = PortableGP("exact", Z=Z, w=np.array([1.0, -1.0]), mean_constant=0.0, outputscale=1.0,
    ...                 lengthscale=np.ones(2), noise=0.1, L=np.linalg.cholesky(K))
    >>> coarse = tabulate(gp, spacing=0.4)[1]
    >>> fine = tabulate_within(gp, spacing=0.4, tolerance=coarse.mean_max_abs / 2)[1]
    >>> fine.spacing, fine.mean_max_abs < coarse.mean_max_abs / 2
    (0.2, True)
    """
    grid, err = tabulate(gp, spacing=spacing, margin=margin, probes=probes)
    for _ in range(int(halvings) if tolerance is not None else 0):
        if err.mean_max_abs <= tolerance:
            break
        spacing = spacing / 2.0
        grid, err = tabulate(gp, spacing=spacing, margin=margin, probes=probes)
    return grid, err

