"""The SGPR training objective (Titsias' collapsed bound) in few passes over the N x M cross-kernel.

For training inputs ``X`` (N rows), inducing points ``Z`` (M), the SE kernel ``k`` of eq. (5) and
``Q = K_xz K_zz^-1 K_zx``, the sparse variant maximises, per data point,

    [ log N(y; m, Q + sigma^2 I) - tr(K_xx - Q) / (2 sigma^2) ] / N,

gpytorch's :class:`~gpytorch.kernels.InducingPointKernel` objective.  gpytorch evaluates it as a
low-rank-plus-diagonal operator with the root ``R = K_xz U^-1`` (``K_zz = U'U``) and differentiates every
operation on the N x M arrays, most of an evaluation's time being elementwise work on ``K_xz`` and its
gradient (docs/benchmarks.md, "Measured once").  Here every
N-sized quantity is reduced to two small products first,

    W = R'R  (M x M),    c = R'(y - m)  (M),

after which the bound is M x M algebra (the Woodbury identity and the determinant lemma with the
Cholesky factor of ``I + W / sigma^2``, gpytorch's capacitance matrix, and ``tr(Q) = tr(W)``), and
those two products have their gradient in closed form (:func:`root_gram`): a handful of passes over
blocks of rows that stay in cache, instead of dozens over N x M arrays.  ``W`` is formed as a Gram
matrix, as gpytorch forms it, so that it stays positive semi-definite when ``K_zz`` is nearly singular
(``V'(K'K)V`` would take fewer products, but on the 100-driver set its largest error, against the
product in extended precision, was two to three orders of magnitude above that of ``R'R``).  The value is gpytorch's to rounding (the
test compares value and gradient on the same model).
"""

import math

import gpytorch
import torch
from linear_operator.utils.cholesky import psd_safe_cholesky


def _se(X, Z, ls, s):
    """``s exp(-|x - z|^2_l / 2)`` (N, M), built in place (no N x M x d temporary)."""
    xs, zs = X / ls, Z / ls
    sq = None
    for d in range(X.shape[1]):
        t = (xs[:, d:d + 1] - zs[:, d]).square_()
        sq = t if sq is None else sq.add_(t)
    return sq.mul_(-0.5).exp_().mul_(s)


#: rows of ``X`` per block of :func:`root_gram`: a block's ``K`` (rows x M) stays in cache, and no N x M array is made.
#: Blocks of 1,024 to 2,560 rows were equally fast on the 100-driver set (97,200 rows, 50 inducing points); the
#: largest is taken, so that a fit of up to 2,560 rows (the default and G1 studies' are 2,155-2,160) is one block:
#: the same operations in the same order as the unblocked products, bit for bit
BLOCK_ROWS = 2560


class _RootGram(torch.autograd.Function):
    """``(R'R, R'r)`` of the root ``R = K V`` (N, M) of the SE cross-kernel ``K = k(X, Z)`` and ``V`` (M, M),
    for a residual ``r`` (N,); differentiable in ``Z``, ``l``, ``s``, ``r`` and ``V`` (the training inputs are
    data), with the gradient in closed form.  ``R'R`` is formed as a Gram matrix, so that it is positive
    semi-definite to rounding however ill-conditioned ``V`` is (as gpytorch forms it).

    Both passes run over blocks of :data:`BLOCK_ROWS` rows, accumulating the M x M and M-sized sums.  The
    forward pass keeps each block's ``K`` and ``R`` for the backward pass (two N x M arrays in all, within the
    sizing's :data:`pipeline.gp.memory.INDUCING_COPIES`): making them again there cost an exponential per entry
    and one product, 13 % of the forward and backward passes at 97,200 x 50 (docs/benchmarks.md, "Measured
    once"), for the same numbers bit for bit.  No other N x M array is made: a block's products and
    gradients stay in cache, where gpytorch's whole ``K``, ``R`` and their gradients (N x M each) went through
    memory several times an evaluation.  The sums are the unblocked ones to rounding (tests/test_gp_marginal.py
    compares them).
    """

    @staticmethod
    def forward(ctx, X, Z, ls, s, r, V):
        n, m = X.shape[0], Z.shape[0]
        W, c = X.new_zeros(m, m), X.new_zeros(m)
        kept = [] if any(ctx.needs_input_grad) else None
        for i in range(0, n, BLOCK_ROWS):
            K = _se(X[i:i + BLOCK_ROWS], Z, ls, s)
            R = K @ V
            W.addmm_(R.mT, R)
            c.addmv_(R.mT, r[i:i + BLOCK_ROWS])
            if kept is not None:
                kept.append((K, R))
        ctx.save_for_backward(X, Z, ls, s, r, V)
        ctx.kept = kept
        return W, c

    @staticmethod
    def backward(ctx, gW, gc):
        X, Z, ls, s, r, V = ctx.saved_tensors
        kept = ctx.kept
        n, m = X.shape[0], Z.shape[0]
        gS = gW + gW.mT
        dr = X.new_empty(n) if ctx.needs_input_grad[4] else None
        dV = X.new_zeros(m, m)
        col, EX, quad_x, total = X.new_zeros(m), X.new_zeros(m, X.shape[1]), X.new_zeros(X.shape[1]), X.new_zeros(())
        for b, i in enumerate(range(0, n, BLOCK_ROWS)):
            Xb, rb = X[i:i + BLOCK_ROWS], r[i:i + BLOCK_ROWS]
            K, R = kept[b]
            GR = torch.addr(R @ gS, rb, gc)             # dL/dR
            if dr is not None:
                dr[i:i + BLOCK_ROWS] = R @ gc
            dV.addmm_(K.mT, GR)
            E = (GR @ V.mT).mul_(K)                     # dL/dK * K; dL/d(sq) = -E / 2,
            col += E.sum(0)                             # sq = sum_d (x_d - z_d)^2 / l_d^2
            quad_x += E.sum(1) @ Xb.square()
            EX.addmm_(E.mT, Xb)                         # (M, d): sum_n E[n, m] x_n
            total += E.sum()
        dZ = (EX - col[:, None] * Z) / ls.square()      # d sq / d z_d = -2 (x_d - z_d) / l_d^2
        quad = quad_x - 2.0 * (Z * EX).sum(0) + col @ Z.square()
        dls = quad / ls.pow(3)                          # d sq / d l_d = -2 (x_d - z_d)^2 / l_d^3
        ds = total / s                                  # d K / d s = K / s
        return None, dZ, dls, ds, dr, dV if ctx.needs_input_grad[5] else None


def root_gram(X, Z, lengthscale, outputscale, r, V):
    """``(R'R, R'r)`` with ``R = k(X, Z) V`` for the SE kernel of eq. (5), with its gradient in closed form.

    Parameters
    ----------
    X : Tensor (N, d)
        Training inputs (not differentiated).
    Z : Tensor (M, d)
    lengthscale : Tensor (d,)
    outputscale : Tensor ()
    r : Tensor (N,)
    V : Tensor (M, M)

    Returns
    -------
    Tensor (M, M), Tensor (M,)

    Examples
    --------
    >>> import torch
    >>> f64 = dict(dtype=torch.float64)
    >>> X, Z = torch.tensor([[0.0, 0.0], [1.0, 2.0]], **f64), torch.tensor([[0.0, 1.0]], **f64)
    >>> W, c = root_gram(X, Z, torch.tensor([1.0, 2.0], **f64), torch.tensor(3.0, **f64), torch.ones(2, **f64),
    ...                  torch.eye(1, **f64))
    >>> k = 3.0 * torch.exp(-0.5 * torch.tensor([0.25, 1.25], **f64))
    >>> bool(torch.isclose(W[0, 0], (k * k).sum()) and torch.isclose(c[0], k.sum()))
    True
    """
    return _RootGram.apply(X, Z, lengthscale, outputscale, r, V)


def collapsed_bound(X, y, Z, mean, lengthscale, outputscale, noise, inducing_covar):
    """The module doc's bound times N (the log marginal likelihood of Q + sigma^2 I minus the trace term).

    ``inducing_covar`` is ``K_zz`` (M, M), computed by the caller with the model's own kernel so that its
    factor (and jitter, :func:`~linear_operator.utils.cholesky.psd_safe_cholesky`) is gpytorch's.
    """
    n = y.shape[0]
    U = psd_safe_cholesky(inducing_covar, upper=True)
    Uinv = torch.linalg.solve_triangular(U, torch.eye(U.shape[-1], dtype=U.dtype, device=U.device), upper=True)
    r = y - mean
    W, c = root_gram(X, Z, lengthscale, outputscale, r, Uinv)      # R'R and R'r with R = K_xz U^-1
    cap = torch.eye(W.shape[0], dtype=W.dtype, device=W.device) + W / noise
    Lc = psd_safe_cholesky(cap)
    Rr = c / noise
    quad = r.dot(r) / noise - Rr.dot(torch.cholesky_solve(Rr.unsqueeze(-1), Lc).squeeze(-1))
    logdet = 2.0 * torch.log(torch.diagonal(Lc)).sum() + n * torch.log(noise)
    trace = (n * outputscale - torch.diagonal(W).sum()) / noise      # tr(K_xx - Q) / sigma^2; k(x, x) = s
    return -0.5 * (quad + logdet + n * math.log(2.0 * math.pi) + trace)


class SparseMarginalLogLikelihood(gpytorch.mlls.ExactMarginalLogLikelihood):
    """gpytorch's SGPR objective (:class:`~gpytorch.mlls.ExactMarginalLogLikelihood` of a model whose
    ``covar_module`` is an :class:`~gpytorch.kernels.InducingPointKernel` over a scaled RBF kernel, with a
    Gaussian likelihood), evaluated as in the module doc.

    Called as gpytorch's, ``mll(model(X), y)``; the bound is computed from the model's training inputs and
    hyperparameters (the lazily evaluated kernel of ``model(X)`` is not formed).
    """

    def forward(self, function_dist, target, *params, **kwargs):
        model = self.model
        X = model.train_inputs[0]
        if function_dist.event_shape.numel() != X.shape[0]:
            raise ValueError("SparseMarginalLogLikelihood evaluates the model at its training inputs only")
        ipk = model.covar_module
        scale = ipk.base_kernel
        ls = scale.base_kernel.lengthscale.reshape(-1).expand(X.shape[-1])
        Z = ipk.inducing_points
        Kzz = scale(Z, Z).to_dense()
        noise = self.likelihood.noise.reshape(())
        mean = function_dist.mean
        res = collapsed_bound(X, target, Z, mean, ls, scale.outputscale, noise, Kzz)
        for _, module, prior, closure, _ in self.named_priors():
            res = res.add(prior.log_prob(closure(module)).sum())
        return res.div(target.shape[0])
