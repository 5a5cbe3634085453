"""Bayesian inference of disc coefficients from a 3D track: priors, likelihood, emcee, reports.

``fit`` samples the posterior in memory; ``run_fit`` also writes ``posterior.json``, the chain,
``corner.png``, ``predictive.png`` and ``fit.rrd``; ``fit-throw`` is the command.

Likelihood: the raw (independent) measurements with their noise sigma are the default and are
calibrated; a diagonal likelihood on the smoothed track is not (its samples are correlated), see
:data:`inference.fitting.DEFAULT_LIKELIHOOD`. Footage mode (initial state unknown) priors are
documented in :mod:`inference.initial`; the coefficients' default bounds in
:mod:`inference.priors`; a fit's warnings (prior edges, misfit) in :mod:`inference.checks`.
"""

from dynamics.userwarnings import print_warnings

from .attitude import AttitudeData, AttitudeTerm
from .calibration import coverage_summary, covers
from .checks import (
    FitWarning,
    assess_errors,
    prior_edge_warnings,
    residual_tests,
    track_warnings,
)
from .common_scale import CommonScale, ScaleMarginal
from .correlated import ErrorCorrelation, TemporalWhitener, correlation_summary
from .data import MEASUREMENT_COLUMNS, TRACK_COLUMNS, TrackData
from .error_model import (
    ErrorModel,
    ResidualSeries,
    at_bound,
    column_basis,
    component_errors,
    estimate_error_model,
    refit_errors,
)
from .fitting import (
    DEFAULT_LIKELIHOOD,
    ERROR_MODES,
    LeastSquaresFit,
    build_posterior,
    fit,
    least_squares_fit,
    resolve_likelihood,
    starting_points,
)
from .initial import ANGLE_PRIORS, footage_priors, quadratic_fit
from .likelihood import TrackLikelihood
from .parameters import (
    DEFAULT_FREE,
    FOOTAGE_NUISANCE,
    HELD_INITIAL,
    INITIAL_NAMES,
    ParameterSpace,
    literature_mean,
    parse_free,
)
from .posterior import LogPosterior
from .priors import (
    DEFAULT_BOUNDS,
    PRIOR_SETS,
    THESIS_BOUNDS,
    Prior,
    PriorSet,
    default_prior,
    load_priors,
    parse_prior,
)
from .report import load_chain, write_chain, write_posterior_json
from .result import PERCENTILES, Posterior
from .ridge import RidgeTransform, ShearedPosterior, profile_ridge
from .run import run_fit
from .sampler import ChainResult, Optimum, initial_ball, jacobian, optimize, run_sampler
from .synthetic import synthetic_track, true_positions

__all__ = [
    "ANGLE_PRIORS",
    "AttitudeData",
    "AttitudeTerm",
    "ChainResult",
    "CommonScale",
    "ResidualSeries",
    "RidgeTransform",
    "ScaleMarginal",
    "ShearedPosterior",
    "DEFAULT_BOUNDS",
    "DEFAULT_FREE",
    "DEFAULT_LIKELIHOOD",
    "ERROR_MODES",
    "ErrorModel",
    "ErrorCorrelation",
    "FOOTAGE_NUISANCE",
    "FitWarning",
    "HELD_INITIAL",
    "INITIAL_NAMES",
    "LeastSquaresFit",
    "LogPosterior",
    "MEASUREMENT_COLUMNS",
    "Optimum",
    "PERCENTILES",
    "PRIOR_SETS",
    "ParameterSpace",
    "Posterior",
    "Prior",
    "PriorSet",
    "THESIS_BOUNDS",
    "TRACK_COLUMNS",
    "TemporalWhitener",
    "TrackData",
    "TrackLikelihood",
    "assess_errors",
    "at_bound",
    "build_posterior",
    "column_basis",
    "component_errors",
    "correlation_summary",
    "coverage_summary",
    "covers",
    "default_prior",
    "estimate_error_model",
    "fit",
    "footage_priors",
    "initial_ball",
    "profile_ridge",
    "jacobian",
    "least_squares_fit",
    "literature_mean",
    "load_chain",
    "load_priors",
    "optimize",
    "parse_free",
    "parse_prior",
    "print_warnings",
    "prior_edge_warnings",
    "quadratic_fit",
    "refit_errors",
    "residual_tests",
    "resolve_likelihood",
    "run_fit",
    "run_sampler",
    "starting_points",
    "synthetic_track",
    "track_warnings",
    "true_positions",
    "write_chain",
    "write_posterior_json",
]
