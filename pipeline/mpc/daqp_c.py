"""DAQP's C solver called from compiled code: the QP engine's workspaces without the Python wrapper.

The QP engine (:mod:`pipeline.mpc.qp`) solves small dense QPs (20 variables, 60 bounds for N = 10 and
two AVs) in a few microseconds each; through ``daqp.Model`` every call also pays the wrapper's
argument checks, copies and result dictionary, and the GP-MPC's SQP returns to Python around every
QP.  This module calls the same C functions that ``daqp.Model`` calls (``setup_daqp_main``,
``daqp_set_soft_weights``, ``daqp_update_ldp``, ``daqp_solve``; exported by the ``daqp`` extension
module itself) from numba, with the same arguments in the same order, so a whole controller step
runs in one compiled call and its numbers are the wrapper's bit for bit.

The struct layouts are DAQP 0.11.0's (``csrc/include/types.h`` and ``api.h`` of its source
distribution, measured with ``offsetof`` on x86-64); :func:`available` checks the installed
version and the one layout fact it can (the settings pointer, against ``daqp_default_settings``),
and the QP engine uses ``daqp.Model`` when it says no.  The SQP's matrix-vector product ``C x``
(:mod:`pipeline.mpc.sqp`) goes through the same OpenBLAS ``dgemv`` that numpy's ``@`` uses (the
``libscipy_openblas64_`` bundled with numpy), so it too is numpy's to the last bit.

Examples
--------
>>> ok, why = available()
>>> isinstance(ok, bool)
True
"""

import ctypes
import glob
import os
from importlib import metadata

import numpy as np
from llvmlite import binding
from numba import njit, types

VERSION = "0.11.0"
# DAQP 0.11.0, LP64: sizes and byte offsets
WORK_SIZE, WORK_SETTINGS, WORK_SENSE = 328, 224, 64
SETTINGS_SIZE, SET_PRIMAL_TOL, SET_DUAL_TOL, SET_ITER_LIMIT = 136, 0, 8, 44
PROBLEM_WORDS = 10      # DAQPProblem, 80 bytes as int64 words: [n | m], [ms | pad], H, f, A, bupper, blower,
P_H, P_F, P_A, P_BU, P_BL, P_SENSE = 2, 3, 4, 5, 6, 7     # sense, break_points, [nh | problem_type]
RESULT_WORDS = 8        # DAQPResult, 64 bytes: x, lam, fval, soft_slack, [exitflag | iter], nodes, times
R_X, R_LAM, R_EXITFLAG_INT32 = 0, 1, 8
UPDATE_RINV, UPDATE_M, UPDATE_V, UPDATE_D, UPDATE_SENSE = 1, 2, 4, 8, 16
CBLAS_COL_MAJOR, CBLAS_TRANS = 102, 112

_u64, _i32, _i64, _f64 = ctypes.c_uint64, ctypes.c_int32, ctypes.c_int64, ctypes.c_double
_STATE = {}

# the C functions the compiled code calls (pointers as 64-bit integers), resolved once _load() has loaded them
_p, _i = types.uint64, types.int32
setup_daqp_main = types.ExternalFunction("setup_daqp_main", _i(_p, _p, _p, _i))
daqp_set_soft_weights = types.ExternalFunction("daqp_set_soft_weights", _i(_p, _p, _p, _p, _p))
daqp_update_ldp = types.ExternalFunction("daqp_update_ldp", _i(_i, _p, _p))
daqp_solve = types.ExternalFunction("daqp_solve", types.void(_p, _p))
cblas_dgemv = types.ExternalFunction("scipy_cblas_dgemv64_", types.void(_i, _i, types.int64, types.int64, types.float64, _p,
                                                                       types.int64, _p, types.int64, types.float64, _p,
                                                                       types.int64))
memcpy = types.ExternalFunction("memcpy", _p(_p, _p, _p))


def _bind(lib, name, restype, *argtypes):
    fn = getattr(lib, name)
    fn.restype, fn.argtypes = restype, list(argtypes)
    return fn


def _load():
    """The C functions, or the reason they cannot be used (a string)."""
    if "fns" in _STATE or "why" in _STATE:
        return _STATE.get("fns", _STATE.get("why"))
    try:
        version = metadata.version("daqp")
        if version != VERSION:
            raise RuntimeError(f"daqp {version} installed, the compiled path knows {VERSION}'s structs")
        import daqp

        lib = ctypes.CDLL(daqp.__file__)
        libc = ctypes.CDLL(None)
        blas_files = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs",
                                            "libscipy_openblas64_*.so"))
        if len(blas_files) != 1:
            raise RuntimeError("numpy's bundled OpenBLAS not found (numpy.libs/libscipy_openblas64_*.so)")
        fns = {
            "calloc": _bind(libc, "calloc", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t),
            "free": _bind(libc, "free", None, ctypes.c_void_p),
            "allocate_settings": _bind(lib, "allocate_daqp_settings", None, _u64),
            "default_settings": _bind(lib, "daqp_default_settings", None, _u64),
            "free_workspace": _bind(lib, "free_daqp_workspace", None, _u64),
            "free_ldp": _bind(lib, "free_daqp_ldp", None, _u64),
        }
        # the one layout fact that can be checked: work->settings points at the defaults after allocation
        work = fns["calloc"](1, WORK_SIZE)
        fns["allocate_settings"](work)
        sp = _u64.from_address(work + WORK_SETTINGS).value
        defaults = np.zeros(SETTINGS_SIZE // 8)
        fns["default_settings"](defaults.ctypes.data)
        same = sp != 0 and ctypes.string_at(sp, SETTINGS_SIZE) == defaults.tobytes()
        fns["free_workspace"](work)
        fns["free"](work)
        if not same:
            raise RuntimeError("DAQPWorkspace.settings is not where DAQP 0.11.0 has it")
        # the compiled code calls them by name (so numba's on-disk cache holds across processes)
        binding.load_library_permanently(daqp.__file__)
        binding.load_library_permanently(blas_files[0])
        _STATE["fns"] = fns
    except (OSError, AttributeError, RuntimeError, metadata.PackageNotFoundError) as exc:
        _STATE["why"] = str(exc)
    return _STATE.get("fns", _STATE.get("why"))


def available():
    """Whether the compiled DAQP path can be used here: ``(bool, reason)``."""
    got = _load()
    return (True, "") if isinstance(got, dict) else (False, got)


class Workspaces:
    """``B`` DAQP workspaces of one controller and the arrays their problems point at.

    Each rollout has its own workspace (warm-started from its own previous active set), set up by its
    first QP (:func:`qp`) with ``settings`` (``primal_tol``, ``dual_tol``, ``iter_limit``) and the soft
    constraints' weights ``rho`` (reciprocal quadratic) and ``w`` (linear) of every bound, as
    ``daqp.Model.setup`` and ``soft_weights`` set them up.

    Parameters
    ----------
    B, nx, m : int
        Rollouts, variables, bounds (``nx`` simple bounds first).
    settings : dict
    rho, w : float
    """

    def __init__(self, B, nx, m, settings, rho, w):
        fns = _load()
        if not isinstance(fns, dict):
            raise RuntimeError(f"the compiled DAQP path is not available: {fns}")
        self._fns, self._settings = fns, settings
        self._retired = []
        ng = m - nx
        self.work = np.zeros(B, dtype=np.uint64)
        self.flags = np.zeros((B, 3), dtype=np.bool_)      # set up, solved once, last QP had its own H
        self.H, self.f, self.A = np.zeros((B, nx, nx)), np.zeros((B, nx)), np.zeros((B, ng, nx))
        self.bu, self.bl = np.zeros((B, m)), np.zeros((B, m))
        self.sense = np.zeros((B, m), dtype=np.int32)
        self.x, self.lam = np.zeros((B, nx)), np.zeros((B, m))
        self.soft = np.stack([np.full(m, rho), np.full(m, rho), np.full(m, w), np.full(m, w)])
        self.prob = np.zeros((B, PROBLEM_WORDS), dtype=np.int64)
        self.res = np.zeros((B, RESULT_WORDS), dtype=np.int64)
        self.scratch = np.zeros(1)                          # setup_time
        self.settings_image = np.zeros(SETTINGS_SIZE // 8)  # the settings struct with these values (see _new)
        ints = self.prob.view(np.int32)
        for b in range(B):
            ints[b, 0], ints[b, 1], ints[b, 2] = nx, m, nx
            for word, arr in ((P_H, self.H), (P_F, self.f), (P_A, self.A), (P_BU, self.bu), (P_BL, self.bl),
                              (P_SENSE, self.sense)):
                self.prob[b, word] = arr[b].ctypes.data
            self.res[b, R_X], self.res[b, R_LAM] = self.x[b].ctypes.data, self.lam[b].ctypes.data
            self.work[b] = self._new()
        # the arrays qp() takes, in its order (the same arrays for the workspaces' life: renew writes into work)
        self.state = (self.work, self.flags, self.H, self.f, self.A, self.bu, self.bl, self.sense, self.x, self.lam,
                      self.soft, self.prob, self.res, self.scratch, self.settings_image)

    def _new(self):
        fns = self._fns
        work = fns["calloc"](1, WORK_SIZE)
        if not work:
            raise MemoryError("DAQP workspace")
        fns["allocate_settings"](work)
        sp = _u64.from_address(work + WORK_SETTINGS).value
        s = self._settings
        _f64.from_address(sp + SET_PRIMAL_TOL).value = s["primal_tol"]
        _f64.from_address(sp + SET_DUAL_TOL).value = s["dual_tol"]
        _i32.from_address(sp + SET_ITER_LIMIT).value = s["iter_limit"]
        ctypes.memmove(self.settings_image.ctypes.data, sp, SETTINGS_SIZE)
        return work

    def _free(self, work):
        if work:
            self._fns["free_workspace"](int(work))
            self._fns["free_ldp"](int(work))
            self._fns["free"](int(work))

    def renew(self, b):
        """A fresh workspace for rollout ``b`` (after an IPOPT fallback): its next QP sets it up again.  The old one
        is freed with the others (:meth:`close`)."""
        self._retired.append(int(self.work[b]))
        self.work[b] = self._new()
        self.flags[b] = False

    def close(self):
        for b in range(len(self.work)):
            self._free(self.work[b])
            self.work[b] = 0
        while self._retired:
            self._free(self._retired.pop())

    def __del__(self):
        try:
            self.close()
        except Exception:   # interpreter shutdown: the process's memory goes anyway
            pass


@njit(cache=True)
def qp(ws, b, f, A, own_A, hi, lo, H, own_H, H0, sense0):
    """Rollout ``b``'s QP in its own workspace, as ``QPController._qp`` solves it with ``daqp.Model``; DAQP's exit flag.

    ``ws`` is :attr:`Workspaces.state`.  The first QP of a
    workspace sets it up (``H``, ``f``, ``A``, the bounds and ``sense0``); later ones update what
    the wrapper's ``update`` would: ``f`` and the bounds, ``A`` when ``own_A`` (the GP-MPC's rows),
    and ``H`` when ``own_H`` or after a QP with its own (then back to ``H0``, with ``A``).  The
    solution is in ``ws[8][b]`` (x) and ``ws[9][b]`` (the multipliers).
    """
    work, flags, Hs, fs, As, bus, bls, senses, xs, lams, wsoft, prob, res, scratch, settings_image = ws
    fs[b, :] = f
    bus[b, :] = hi
    bls[b, :] = lo
    if not flags[b, 0]:
        Hs[b, :, :] = H
        As[b, :, :] = A
        senses[b, :] = sense0
        prob[b, P_SENSE] = senses[b].ctypes.data     # not a freed workspace's (after renew)
        flag = setup_daqp_main(prob[b].ctypes.data, work[b], scratch.ctypes.data, 0)
        # the settings as they were before the setup (the wrapper restores them: setup may change them)
        pointer = np.zeros(1, dtype=np.uint64)
        memcpy(pointer.ctypes.data, work[b] + np.uint64(WORK_SETTINGS), 8)
        if pointer[0] != 0:
            memcpy(pointer[0], settings_image.ctypes.data, SETTINGS_SIZE)
        daqp_set_soft_weights(work[b], wsoft[0].ctypes.data, wsoft[1].ctypes.data, wsoft[2].ctypes.data, wsoft[3].ctypes.data)
        flags[b, 0], flags[b, 2] = True, own_H
        if flag < 0:
            xs[b, :] = 0.0
            lams[b, :] = 0.0
            return flag
    else:
        mask = UPDATE_V | UPDATE_D
        if own_H or flags[b, 2]:
            Hs[b, :, :] = H if own_H else H0
            As[b, :, :] = A
            mask |= UPDATE_RINV | UPDATE_M
            flags[b, 2] = own_H
        elif own_A:
            As[b, :, :] = A
            mask |= UPDATE_M
        if mask & (UPDATE_RINV | UPDATE_M):
            # a structural update keeps the workspace's active set (the wrapper's default)
            if flags[b, 1]:
                memcpy(prob[b].ctypes.data + np.uint64(8 * P_SENSE), work[b] + np.uint64(WORK_SENSE), 8)
            else:
                prob[b, P_SENSE] = senses[b].ctypes.data
            mask |= UPDATE_SENSE
        daqp_update_ldp(mask, work[b], prob[b].ctypes.data)
    res[b, 2:] = 0
    daqp_solve(res[b].ctypes.data, work[b])
    flags[b, 1] = True
    return res[b].view(np.int32)[R_EXITFLAG_INT32]
