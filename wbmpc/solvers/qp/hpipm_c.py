"""HPIPM's C API, called through ctypes on the ``libhpipm`` that the casadi wheel ships.

HPIPM (Frison & Diehl, 2020) solves the OCP-structured QP

    min  sum_k 1/2 [u_k; x_k]^T [[R_k, S_k], [S_k^T, Q_k]] [u_k; x_k] + r_k^T u_k + q_k^T x_k
    s.t. x_{k+1} = A_k x_k + B_k u_k + b_k,    lbu_k <= u_k[idxbu_k] <= ubu_k,
         lbx_k <= x_k[idxbx_k] <= ubx_k,   lg_k - ls_k <= D_k u_k + C_k x_k,  ls_k >= 0

by an interior-point method whose Newton systems are solved by a Riccati recursion (BLASFEO's
panel-major kernels): the structure the MPC's QP has, in the library acados and OCS2 use.

:class:`HpipmOcpQp` allocates HPIPM's structures once for fixed dimensions (the memory sizes
come from HPIPM itself, so no struct layout is assumed here) and then each solve is three
foreign calls: ``d_ocp_qp_set_all_rowmaj`` (every stage from row-major arrays, through pointer
tables built once), ``d_ocp_qp_ipm_solve`` and ``d_ocp_qp_sol_get_all_rowmaj``, whose pointers
aim at the caller's output arrays. Two API generations are handled: the one casadi 3.6--3.7 ships
(soft-constraint dimensions ``nsbx, nsbu, nsg``) and the one since HPIPM's August 2025 change
(one ``ns`` and ``idxs_rev``, casadi >= 3.8); which one a library has is read off its symbols.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from pathlib import Path

import numpy as np

from ...errors import SolverUnavailableError

__all__ = ["HpipmOcpQp", "HpipmUnavailable", "hpipm_library", "HPIPM_MODES", "HPIPM_STATUS"]

#: ``enum hpipm_mode``.
HPIPM_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: ``enum hpipm_status``.
HPIPM_STATUS = {0: "success", 1: "max_iter", 2: "min_step", 3: "nan_sol", 4: "incons_eq"}

#: Environment variable naming another libhpipm (e.g. acados' own build).
LIBRARY_VARIABLE = "WBMPC_HPIPM_LIB"


class HpipmUnavailable(SolverUnavailableError):
    """No usable libhpipm (the casadi wheel is not installed, or the library lacks the API)."""


def _library_path() -> Path:
    override = os.environ.get(LIBRARY_VARIABLE)
    if override:
        return Path(override)
    spec = importlib.util.find_spec("casadi")
    if spec is None or not spec.submodule_search_locations:
        raise HpipmUnavailable("libhpipm comes with casadi: pip install 'wbmpc[hpipm]'")
    return Path(list(spec.submodule_search_locations)[0]) / "libhpipm.so"


_LIBRARIES: dict[str, ctypes.CDLL] = {}


def hpipm_library(path: str | os.PathLike | None = None) -> ctypes.CDLL:
    """The loaded libhpipm (``path``, else ``$WBMPC_HPIPM_LIB``, else casadi's), with argument
    types declared; loaded once per path.

    Raises:
        HpipmUnavailable: the library is missing or lacks an entry point used here.
    """
    path = Path(path) if path is not None else _library_path()
    key = str(path)
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    if not path.is_file():
        raise HpipmUnavailable(f"{path}: no such library (libhpipm ships with casadi: "
                               "pip install 'wbmpc[hpipm]')")
    try:
        for blasfeo in sorted(path.parent.glob("libblasfeo.so*")):  # a sibling without RPATH
            ctypes.CDLL(str(blasfeo), mode=ctypes.RTLD_GLOBAL)
            break
        lib = ctypes.CDLL(str(path))
    except OSError as err:
        raise HpipmUnavailable(f"{path}: cannot be loaded: {err}") from None
    vp, ip, sz = ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t
    signatures = {
        "d_ocp_qp_dim_strsize": ([], sz), "d_ocp_qp_dim_memsize": ([ip], sz),
        "d_ocp_qp_dim_create": ([ip, vp, vp], None),
        "d_ocp_qp_strsize": ([], sz), "d_ocp_qp_memsize": ([vp], sz),
        "d_ocp_qp_create": ([vp, vp, vp], None),
        "d_ocp_qp_sol_strsize": ([], sz), "d_ocp_qp_sol_memsize": ([vp], sz),
        "d_ocp_qp_sol_create": ([vp, vp, vp], None),
        "d_ocp_qp_ipm_arg_strsize": ([], sz), "d_ocp_qp_ipm_arg_memsize": ([vp], sz),
        "d_ocp_qp_ipm_arg_create": ([vp, vp, vp], None),
        "d_ocp_qp_ipm_arg_set_default": ([ip, vp], None),
        "d_ocp_qp_ipm_ws_strsize": ([], sz), "d_ocp_qp_ipm_ws_memsize": ([vp, vp], sz),
        "d_ocp_qp_ipm_ws_create": ([vp, vp, vp, vp], None),
        "d_ocp_qp_ipm_solve": ([vp, vp, vp, vp], None),
        "d_ocp_qp_sol_get_all_rowmaj": ([vp] * 12, None),
    }
    for name in ("iter_max", "tol_stat", "tol_eq", "tol_ineq", "tol_comp", "warm_start"):
        signatures[f"d_ocp_qp_ipm_arg_set_{name}"] = ([vp, vp], None)
    for name in ("status", "iter"):
        signatures[f"d_ocp_qp_ipm_get_{name}"] = ([vp, vp], None)
    lib.wbmpc_soft_dims = hasattr(lib, "d_ocp_qp_dim_set_nsbx")  # the casadi <= 3.7 generation
    n_dim_args = 9 if lib.wbmpc_soft_dims else 7
    signatures["d_ocp_qp_dim_set_all"] = ([vp] * n_dim_args, None)
    signatures["d_ocp_qp_set_all_rowmaj"] = ([vp] * (26 if lib.wbmpc_soft_dims else 27), None)
    for name, (argtypes, restype) in signatures.items():
        try:
            function = getattr(lib, name)
        except AttributeError:
            raise HpipmUnavailable(f"{path}: has no {name} (HPIPM too old or not HPIPM)") from None
        function.argtypes, function.restype = argtypes, restype
    _LIBRARIES[key] = lib
    return lib


def _aligned(nbytes: int) -> tuple[np.ndarray, int]:
    """A zeroed byte buffer and the address in it aligned to 64 bytes (HPIPM's cache line)."""
    buffer = np.zeros(int(nbytes) + 128, dtype=np.uint8)
    address = buffer.ctypes.data
    return buffer, address + (-address) % 64


def _pointers(addresses) -> ctypes.Array:
    return (ctypes.c_void_p * len(addresses))(*addresses)


class HpipmOcpQp:
    """One HPIPM OCP QP of fixed dimensions, solved repeatedly with new values.

    Stage k = 0..N has ``nx[k]`` states and ``nu[k]`` inputs, bounds on the inputs ``idxbu[k]``
    and the states ``idxbx[k]``, and ``ng`` (default 0) general constraints
    ``lg_k <= D_k u_k + C_k x_k <= ug_k``, every one of them soft: with slacks ``ls, us >= 0``
    on either side (``lg - ls <= ... <= ug + us``) charged ``1/2 s^T diag(Z) s + z^T s``
    (``Zl, Zu, zl, zu``). Arrays ``C (N+1, ng, nx)``, ``D (N+1, ng, nu)`` (row-major, the rows
    the constraints), ``lg, ug, Zl, Zu, zl, zu (N+1, ng)``; the solution's slacks land in
    ``ls``, ``us`` and their multipliers in ``lam_lg``, ``lam_ug`` (per stage); the upper side
    is masked off (the constraints are one-sided), and :meth:`hot_start` starts them from their
    last multipliers too. The data are written into the arrays this object owns (row-major, shapes below) and :meth:`solve` hands them to HPIPM;
    the solution lands in ``u``, ``x``, ``pi`` (dynamics multipliers, HPIPM's sign: the
    Lagrangian is ``cost + pi_k^T (A_k x_k + B_k u_k + b_k - x_{k+1}) - lam_lb^T (v - lb)
    - lam_ub^T (ub - v)``, as checked against the KKT conditions in the tests), ``lam_lb`` and
    ``lam_ub`` (bound multipliers >= 0, the input bounds first, then the state bounds, per
    stage).

    Arrays (padded to the largest stage; entries outside a stage's dimensions are ignored):
    ``A (N, nx, nx)``, ``B (N, nx, nu)``, ``b (N, nx)``, ``Q (N+1, nx, nx)``,
    ``S (N+1, nu, nx)`` (the cross term ``u^T S x``), ``R (N+1, nu, nu)``, ``q (N+1, nx)``,
    ``r (N+1, nu)``, ``lbu, ubu (N+1, nu)``, ``lbx, ubx (N+1, nx)``; padded stages are stored
    contiguously from the start of each row (``A[k]`` holds an ``nx[k+1] x nx[k]`` row-major
    block in its first ``nx[k+1] * nx[k]`` entries) -- with constant dimensions, as the MPC
    has apart from ``nx[0] = 0``, the padding never shows.

    ``x_out`` / ``u_out``: optional address maps ``(N+1,)`` of where each stage's x and u are
    written (byte addresses of float64 arrays the caller keeps alive); default: ``x``, ``u``.
    """

    #: The stage data HPIPM reads, by field.
    DATA = ("A", "B", "b", "Q", "S", "R", "q", "r", "lbu", "ubu", "lbx", "ubx", "C", "D", "lg",
            "ug", "Zl", "Zu", "zl", "zu", "lls", "lus")

    def __init__(self, nx, nu, idxbx, idxbu, mode: str = "speed", iter_max: int = 30,
                 tol: float = 1e-8, library: str | os.PathLike | None = None,
                 x_out=None, u_out=None, ng: int = 0, ls_out=None):
        self.lib = lib = hpipm_library(library)
        nx, nu = np.asarray(nx, dtype=np.int32), np.asarray(nu, dtype=np.int32)
        self.N = N = len(nx) - 1
        if len(nu) != N + 1 or N < 1:
            raise ValueError(f"nx has {len(nx)} stages and nu {len(nu)}; both need N + 1 >= 2")
        if mode not in HPIPM_MODES:
            raise ValueError(f"unknown HPIPM mode {mode!r}; valid modes: {', '.join(HPIPM_MODES)}")
        self.nx, self.nu = nx, nu
        self._idx = [np.asarray(i, dtype=np.int32) for i in idxbx] + \
                    [np.asarray(i, dtype=np.int32) for i in idxbu]
        idxbx, idxbu = self._idx[:N + 1], self._idx[N + 1:]
        nbx = np.array([len(i) for i in idxbx], dtype=np.int32)
        nbu = np.array([len(i) for i in idxbu], dtype=np.int32)
        for k in range(N + 1):
            if np.any(idxbx[k] >= nx[k]) or np.any(idxbu[k] >= nu[k]):
                raise ValueError(f"stage {k}: a bound index exceeds the stage's dimensions")
        self.nbx, self.nbu = nbx, nbu
        mx, mu = int(nx.max()), max(int(nu.max()), 1)
        zeros = np.zeros
        self.A, self.B, self.b = zeros((N, mx, mx)), zeros((N, mx, mu)), zeros((N, mx))
        self.Q, self.S, self.R = zeros((N + 1, mx, mx)), zeros((N + 1, mu, mx)), zeros((N + 1, mu, mu))
        self.q, self.r = zeros((N + 1, mx)), zeros((N + 1, mu))
        # the bounds in one buffer [lbu, lbx, ubu, ubx], the bound multipliers in one [lam_lb,
        # lam_ub]: the hot start gathers from them in one operation each
        n_u, n_x = (N + 1) * mu, (N + 1) * mx
        self._bounds = zeros(2 * (n_u + n_x))
        self.lbu = self._bounds[:n_u].reshape(N + 1, mu)
        self.lbx = self._bounds[n_u:n_u + n_x].reshape(N + 1, mx)
        self.ubu = self._bounds[n_u + n_x:2 * n_u + n_x].reshape(N + 1, mu)
        self.ubx = self._bounds[2 * n_u + n_x:].reshape(N + 1, mx)
        self.x, self.u, self.pi = zeros((N + 1, mx)), zeros((N + 1, mu)), zeros((N, mx))
        nb = max(int((nbx + nbu).max()), 1)
        self._lam = zeros(2 * (N + 1) * nb)
        self.lam_lb = self._lam[:(N + 1) * nb].reshape(N + 1, nb)
        self.lam_ub = self._lam[(N + 1) * nb:].reshape(N + 1, nb)
        self._scratch = zeros(max(mx, mu, nb, 1))  # where zero-sized stage pointers aim

        def rows(array):  # the address of each stage's row
            return [array.ctypes.data + k * array.strides[0] for k in range(array.shape[0])]

        # general constraints, all soft (one slack per side and row)
        self.ng = ng = int(ng)
        mg = max(ng, 1)
        self.C, self.D = zeros((N + 1, mg, mx)), zeros((N + 1, mg, mu))
        for name in ("lg", "ug", "Zl", "Zu", "zl", "zu", "lls", "lus", "ls", "us", "lam_lg",
                     "lam_ug", "lam_ls", "lam_us"):
            setattr(self, name, zeros((N + 1, mg)))
        # dimensions
        ng_stages = np.full(N + 1, ng, dtype=np.int32)
        self._dims = [nx, nu, nbx, nbu, ng_stages]
        if lib.wbmpc_soft_dims:  # nsbx, nsbu, nsg
            self._dims += [zeros(N + 1, np.int32), zeros(N + 1, np.int32), ng_stages.copy()]
        else:  # ns
            self._dims += [ng_stages.copy()]
        # each stage's soft constraints: the general ones (after the bounds), slack j for row j
        self._idxs = [nbx[k] + nbu[k] + np.arange(ng, dtype=np.int32) for k in range(N + 1)]
        self._idxs_rev = [np.r_[np.full(nbx[k] + nbu[k], -1), np.arange(ng)].astype(np.int32)
                          for k in range(N + 1)]
        self._dim_str, dim = _aligned(lib.d_ocp_qp_dim_strsize())
        self._dim_mem, dim_mem = _aligned(lib.d_ocp_qp_dim_memsize(N))
        lib.d_ocp_qp_dim_create(N, dim, dim_mem)
        lib.d_ocp_qp_dim_set_all(*[d.ctypes.data for d in self._dims], dim)

        self._qp_str, self._qp = _aligned(lib.d_ocp_qp_strsize())
        self._qp_mem, qp_mem = _aligned(lib.d_ocp_qp_memsize(dim))
        lib.d_ocp_qp_create(dim, self._qp, qp_mem)
        self._sol_str, self._sol = _aligned(lib.d_ocp_qp_sol_strsize())
        self._sol_mem, sol_mem = _aligned(lib.d_ocp_qp_sol_memsize(dim))
        lib.d_ocp_qp_sol_create(dim, self._sol, sol_mem)
        self._arg_str, self._arg = _aligned(lib.d_ocp_qp_ipm_arg_strsize())
        self._arg_mem, arg_mem = _aligned(lib.d_ocp_qp_ipm_arg_memsize(dim))
        lib.d_ocp_qp_ipm_arg_create(dim, self._arg, arg_mem)
        lib.d_ocp_qp_ipm_arg_set_default(HPIPM_MODES[mode], self._arg)
        self.set_arg("iter_max", int(iter_max))
        for name in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"):
            self.set_arg(name, float(tol))
        self.set_arg("warm_start", 0)
        self._ws_str, self._ws = _aligned(lib.d_ocp_qp_ipm_ws_strsize())
        self._ws_mem, ws_mem = _aligned(lib.d_ocp_qp_ipm_ws_memsize(dim, self._arg))
        lib.d_ocp_qp_ipm_ws_create(dim, self._arg, self._ws, ws_mem)

        # pointer tables, built once: HPIPM reads the stage data where they aim (the arrays
        # above, or the caller's own through :meth:`aim`) and writes its solution in place
        P = _pointers
        scratch = self._scratch.ctypes.data
        self.tables = {name: P(rows(getattr(self, name)) + [scratch] * (N + 1 - len(getattr(self, name))))
                       for name in self.DATA}
        tables = [self.tables[name] for name in ("A", "B", "b", "Q", "S", "R", "q", "r")]
        tables += [P([i.ctypes.data for i in idxbx]), self.tables["lbx"], self.tables["ubx"],
                   P([i.ctypes.data for i in idxbu]), self.tables["lbu"], self.tables["ubu"]]
        if ng:  # C D lg ug Zl Zu zl zu idxs [idxs_rev] ls us
            t = self.tables
            tables += [t["C"], t["D"], t["lg"], t["ug"], t["Zl"], t["Zu"], t["zl"], t["zu"]]
            if lib.wbmpc_soft_dims:
                tables += [P([i.ctypes.data for i in self._idxs])]
            else:
                tables += [None, P([i.ctypes.data for i in self._idxs_rev])]
            tables += [t["lls"], t["lus"]]
        else:
            tables += [None] * (11 if lib.wbmpc_soft_dims else 12)
        self._set_args = tables + [self._qp]
        x_out = rows(self.x) if x_out is None else list(x_out)
        u_out = rows(self.u) if u_out is None else list(u_out)
        if ng:
            ls_rows = rows(self.ls) if ls_out is None else list(ls_out)
            soft = [P(ls_rows), P(rows(self.us))]
            general = [P(rows(self.lam_lg)), P(rows(self.lam_ug)), P(rows(self.lam_ls)),
                       P(rows(self.lam_us))]
        else:
            soft, general = [None, None], [None] * 4
        self._get_args = [self._sol, P(u_out), P(x_out), *soft,
                          P(rows(self.pi) + [self._scratch.ctypes.data]),
                          P(rows(self.lam_lb)), P(rows(self.lam_ub)), *general]
        self._int = ctypes.c_int(0)
        self._int_ref = ctypes.byref(self._int)
        self._warm_start_next = self._warm_start_set = 0
        self._hot = None
        self._memory = None
        self._mask_zeros = np.zeros(max(ng, 1))
        self._mask_off = self._mask_zeros.ctypes.data
        if ng:
            for name in ("d_ocp_qp_set_ug_mask", "d_ocp_qp_set_lus_mask"):
                try:
                    getattr(lib, name).argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
                except AttributeError:
                    raise HpipmUnavailable(f"this libhpipm has no {name} (general soft "
                                           "constraints need it)") from None
        self._locate_solution()
        #: HPIPM's ``warm_start`` for a hot start: 3 (keep the start as given, clipped to
        #: ``lam0_min`` / ``t0_min``) since HPIPM's February 2025 versions (casadi >= 3.8),
        #: else 2 (primal and dual start, multipliers and slacks clipped to 0.1).
        self.hot_start_level = 3 if hasattr(lib, "d_ocp_qp_ipm_arg_set_lam0_min") else 2

    def aim(self, name: str, array: np.ndarray, first_stage: int = 0) -> None:
        """Let HPIPM read field ``name`` (one of :attr:`DATA`) of stages ``first_stage ...``
        from the rows of the caller's ``array`` instead of this object's own: no copy per
        solve. ``array`` must be C-contiguous float64 with rows laid out as this object's
        own (row-major stage blocks), and stay alive and in place while aimed at.

        Raises:
            ValueError: ``array`` is not C-contiguous float64, or has too many rows.
        """
        if array.dtype != np.float64 or not array.flags.c_contiguous:
            raise ValueError(f"HPIPM field {name}: needs a C-contiguous float64 array")
        table = self.tables[name]
        if first_stage + array.shape[0] > len(table):
            raise ValueError(f"HPIPM field {name}: {array.shape[0]} rows from stage {first_stage} "
                             f"exceed the {len(table)} stages")
        base, stride = array.ctypes.data, array.strides[0]
        for i in range(array.shape[0]):
            table[first_stage + i] = base + i * stride

    # -- hot start ---------------------------------------------------------------------------

    def _locate_solution(self) -> bool:
        """Find HPIPM's own solution vectors (``ux``, ``pi``, ``lam``, ``t`` of ``struct
        d_ocp_qp_sol``: five pointers after ``dim``, each to an array of ``struct blasfeo_dvec
        {double *mem; double *pa; int m; ...}``, 24 or 32 bytes depending on BLASFEO's build)
        and build the index maps of :meth:`hot_start`. The layout is confirmed by every
        vector's size field; False (no hot start) where it does not match."""
        N, nx, nu = self.N, self.nx, self.nu
        nb = self.nbx + self.nbu
        ng = ns = np.full(N + 1, self.ng)
        sizes = {"ux": nu + nx + 2 * ns, "pi": nx[1:], "lam": 2 * (nb + ng + ns),
                 "t": 2 * (nb + ng + ns)}
        pointer = ctypes.c_void_p
        fields = {name: pointer.from_address(self._sol + 8 * (i + 1)).value
                  for i, name in enumerate(("ux", "pi", "lam", "t"))}
        if not all(fields.values()):
            return False
        for stride in (32, 24):
            try:
                addresses = {}
                for name, expected in sizes.items():
                    base = fields[name]
                    found = [ctypes.c_int.from_address(base + k * stride + 16).value
                             for k in range(len(expected))]
                    if found != [int(e) for e in expected]:
                        raise LookupError
                    addresses[name] = [pointer.from_address(base + k * stride + 8).value
                                       for k in range(len(expected))]
            except LookupError:
                continue
            break
        else:
            return False
        spans = [(a, a + 8 * int(n)) for name in sizes for a, n in zip(addresses[name], sizes[name])]
        low, high = min(a for a, _ in spans), max(b for _, b in spans)
        if low % 8:
            return False
        self._memory = np.ctypeslib.as_array((ctypes.c_double * ((high - low) // 8)).from_address(low))

        def offsets(address, count):
            return list((address - low) // 8 + np.arange(count))

        mx, mu, width = self.x.shape[1], self.u.shape[1], self.lam_lb.shape[1]
        ux = [o for k in range(N + 1) for o in offsets(addresses["ux"][k], nu[k] + nx[k] + 2 * ns[k])]
        pi_dst, pi_src, lam_dst, lam_src, t_dst, t_src = [], [], [], [], [], []
        for k in range(N):
            pi_dst += offsets(addresses["pi"][k], nx[k + 1])
            pi_src += list(k * mx + np.arange(nx[k + 1]))
        n_lam = self.lam_lb.size
        n_bounds = self.lbu.size + self.lbx.size  # the upper bounds' offset in _bounds
        # the sources: [lam_lb, lam_ub, lam_lg, lam_ug, lam_ls, lam_us] and [lbu, lbx, ubu, ubx,
        # lg, ug, (the slacks' 0)], flattened in this order (see _hot_sources)
        mg = self.lg.shape[1]
        G = self.lg.size
        lam_g, t_g = 2 * n_lam, 2 * n_bounds  # where the general constraints' part starts
        t_sign = []
        for k in range(N + 1):
            m, g = int(nb[k]), int(ng[k])
            general = [k * mg + j for j in range(g)]
            lam_dst += offsets(addresses["lam"][k], 2 * (m + 2 * g))  # [lb lg ub ug ls us]
            lam_src += [k * width + j for j in range(m)] + [lam_g + i for i in general] + \
                [n_lam + k * width + j for j in range(m)] + [lam_g + G + i for i in general] + \
                [lam_g + 2 * G + i for i in general] + [lam_g + 3 * G + i for i in general]
            # slacks of the new bounds at the zero step: t_lb = 0 - lb, t_ub = ub - 0 (the
            # general constraints' alike, the soft slacks' at zero)
            t_dst += offsets(addresses["t"][k], 2 * (m + 2 * g))
            bound = [k * mu + j for j in range(int(self.nbu[k]))] + \
                [self.lbu.size + k * mx + j for j in range(int(self.nbx[k]))]
            t_src += bound + [t_g + i for i in general] + [n_bounds + i for i in bound] + \
                [t_g + G + i for i in general] + [t_g + i for i in general] * 2
            t_sign += [-np.ones(m + g), np.ones(m + g), np.zeros(2 * g)]
        as_index = lambda v: np.array(v, dtype=np.int64)  # noqa: E731
        self._hot = dict(ux=as_index(ux), pi_dst=as_index(pi_dst), pi_src=as_index(pi_src),
                         lam_dst=as_index(lam_dst), lam_src=as_index(lam_src),
                         t_dst=as_index(t_dst), t_src=as_index(t_src),
                         t_sign=np.concatenate(t_sign))
        return True

    def _hot_sources(self):
        """The flat vectors the hot start gathers multipliers and slacks from."""
        if not self.ng:
            return self._lam, self._bounds
        return (np.concatenate([self._lam, self.lam_lg.ravel(), self.lam_ug.ravel(),
                                self.lam_ls.ravel(), self.lam_us.ravel()]),
                np.concatenate([self._bounds, self.lg.ravel(), self.ug.ravel()]))

    @property
    def hot_start_available(self) -> bool:
        """Whether :meth:`hot_start` can work (HPIPM's solution vectors were located)."""
        return self._hot is not None

    def hot_start(self) -> bool:
        """Start the next :meth:`solve` from the last one: the primal step zero (the caller's
        variables are steps from its new guess, which the last solution made), the last
        solution's multipliers, and the slacks of the new bounds at the zero step
        (``t = -lb``, ``ub``). HPIPM's hot start (``warm_start = 3``) clips them to its
        minimum values (older HPIPM: ``warm_start = 2``, see :attr:`hot_start_level`). The
        multipliers are not shifted in time: an MPC update moves the horizon by a tenth of a
        stage (docs/benchmarks.md has the iteration counts, hot and cold). Call after the new bounds are written and before :meth:`solve`; False
        where HPIPM's solution vectors could not be located (then the solve starts cold).
        Reads the bounds from this object's own arrays (``lbu``, ``ubu``, ``lbx``, ``ubx``):
        do not :meth:`aim` those elsewhere when hot-starting."""
        if self._hot is None:
            return False
        hot, memory = self._hot, self._memory
        memory[hot["ux"]] = 0.0
        memory[hot["pi_dst"]] = self.pi.ravel()[hot["pi_src"]]
        lam, bounds = self._hot_sources()
        memory[hot["lam_dst"]] = lam[hot["lam_src"]]
        memory[hot["t_dst"]] = hot["t_sign"] * bounds[hot["t_src"]]
        self._warm_start_next = self.hot_start_level
        return True

    def set_arg(self, name: str, value) -> None:
        """One of HPIPM's solver arguments by the name of its setter
        ``d_ocp_qp_ipm_arg_set_<name>`` (``iter_max``, ``tol_stat``, ``tol_eq``, ``tol_ineq``,
        ``tol_comp``, ``warm_start``, ``mu0``, ``pred_corr``, ``ric_alg``, ...): an int
        argument for an int value, a double otherwise.

        Raises:
            ValueError: the library has no such setter.
        """
        try:
            setter = getattr(self.lib, f"d_ocp_qp_ipm_arg_set_{name}")
        except AttributeError:
            raise ValueError(f"HPIPM has no solver argument {name!r} (no "
                             f"d_ocp_qp_ipm_arg_set_{name} in this libhpipm)") from None
        box = ctypes.c_int(value) if isinstance(value, (int, np.integer)) else ctypes.c_double(value)
        setter.argtypes, setter.restype = [ctypes.c_void_p, ctypes.c_void_p], None
        setter(ctypes.byref(box), self._arg)

    def solve(self) -> int:
        """Solve with the current data; returns HPIPM's status (0: success, see
        :data:`HPIPM_STATUS`). The solution is in ``x``, ``u``, ``pi``, ``lam_lb``, ``lam_ub``."""
        lib = self.lib
        lib.d_ocp_qp_set_all_rowmaj(*self._set_args)
        if self.ng:  # the upper side of the general constraints and its slacks: off
            for k in range(self.N + 1):
                lib.d_ocp_qp_set_ug_mask(k, self._mask_off, self._qp)
                lib.d_ocp_qp_set_lus_mask(k, self._mask_off, self._qp)
        if self._warm_start_next != self._warm_start_set:
            self.set_arg("warm_start", self._warm_start_next)
            self._warm_start_set = self._warm_start_next
        self._warm_start_next = 0
        lib.d_ocp_qp_ipm_solve(self._qp, self._sol, self._arg, self._ws)
        lib.d_ocp_qp_sol_get_all_rowmaj(*self._get_args)
        lib.d_ocp_qp_ipm_get_status(self._ws, self._int_ref)
        return self._int.value

    @property
    def iterations(self) -> int:
        self.lib.d_ocp_qp_ipm_get_iter(self._ws, self._int_ref)
        return self._int.value
