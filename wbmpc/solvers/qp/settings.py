"""One table that translates the generic QP settings (tolerances, iteration and time limits)
to each backend's own keywords; everything else is left at the backends' defaults."""

from __future__ import annotations

from .backend import QPSettings

__all__ = ["SETTING_NAMES", "backend_settings"]

#: Generic setting -> the backend's own option name(s). Missing: the backend has no such option.
SETTING_NAMES: dict[str, dict[str, tuple[str, ...]]] = {
    "proxqp": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",)},
    "piqp": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",)},
    "osqp": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",),
             "time_limit_s": ("time_limit",)},
    "clarabel": {"eps_abs": ("tol_gap_abs", "tol_feas"), "eps_rel": ("tol_gap_rel",),
                 "max_iter": ("max_iter",), "time_limit_s": ("time_limit",)},
    "scs": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iters",),
            "time_limit_s": ("time_limit_secs",)},
    "qpalm": {"eps_abs": ("eps_abs",), "eps_rel": ("eps_rel",), "max_iter": ("max_iter",),
              "time_limit_s": ("time_limit",)},
    "highs": {"eps_abs": ("primal_feasibility_tolerance", "dual_feasibility_tolerance"),
              "time_limit_s": ("time_limit",)},
    "daqp": {"eps_abs": ("primal_tol",), "max_iter": ("iter_limit",),
             "time_limit_s": ("time_limit",)},
    "quadprog": {},
    "cvxopt": {"eps_abs": ("abstol", "feastol"), "eps_rel": ("reltol",), "max_iter": ("maxiters",)},
    "kvxopt": {"eps_abs": ("abstol", "feastol"), "eps_rel": ("reltol",), "max_iter": ("maxiters",)},
    "ecos": {"eps_abs": ("abstol", "feastol"), "eps_rel": ("reltol",), "max_iter": ("max_iters",)},
    "pyqpmad": {"eps_abs": ("tolerance",), "max_iter": ("max_iter",)},
    # HPIPM's own names (CasADi's ``hpipm`` options dict): stationarity, equality, inequality
    # and complementarity tolerances
    "hpipm-casadi": {"eps_abs": ("res_g_max", "res_b_max", "res_d_max", "res_m_max"),
                     "max_iter": ("iter_max",)},
    # HPIPM's C API (d_ocp_qp_ipm_arg_set_*)
    "hpipm": {"eps_abs": ("tol_stat", "tol_eq", "tol_ineq", "tol_comp"), "max_iter": ("iter_max",)},
    "gurobi": {"eps_abs": ("OptimalityTol", "FeasibilityTol"), "max_iter": ("BarIterLimit",),
               "time_limit_s": ("TimeLimit",)},
}


# Values a backend cannot take: a floor on tolerances (an interior-point method stops making
# progress below ~1e-10 in double precision; 0 relative tolerance is refused by some).
_FLOORS = {"eps_abs": 1e-12, "eps_rel": 0.0}


# ECOS refuses a zero relative tolerance and reports "inaccurate" below ~1e-8 on these QPs
_BACKEND_FLOORS = {"ecos": {"eps_abs": 1e-7, "eps_rel": 1e-7},
                   # through CasADi (every variable bounded at +-1e8), HPIPM stalls at its
                   # iteration limit below ~1e-9 on these QPs (1e-8: 2e-9 on the steps)
                   "hpipm-casadi": {"eps_abs": 1e-8}, "hpipm": {"eps_abs": 1e-10}}


# Options every solve of a backend gets unless the config overrides them. OSQP's solution
# polishing (an active-set refinement) makes its answers exact when it succeeds.
_DEFAULT_OPTIONS = {"osqp": {"polishing": True, "raise_error": False},
                    "highs": {"output_flag": False}}


def backend_settings(backend: str, settings: QPSettings) -> dict:
    """The backend's own keyword arguments for the generic settings (:data:`SETTING_NAMES`)."""
    names = SETTING_NAMES.get(backend, {})
    out = dict(_DEFAULT_OPTIONS.get(backend, {}))
    for generic in ("eps_abs", "eps_rel", "max_iter", "time_limit_s"):
        value = getattr(settings, generic)
        if value is None:
            continue
        floor = _BACKEND_FLOORS.get(backend, {}).get(generic, _FLOORS.get(generic))
        if floor is not None:
            value = max(value, floor)
        for name in names.get(generic, ()):
            out[name] = value
    out.update(settings.options)
    return out
