"""The batch tool: configs, builders, trials, executors, records, evaluation, reports, benchmarks.

Only this layer (and the CLI above it) reads configs, catches broadly, or imports pandas,
matplotlib or click.
"""

from .builders import build_controller, build_costs, build_ocp, build_plant, build_reference
from .config import ExperimentConfig, TrajectoryConfig, config_hash
from .evaluate import EvaluationResult, compare, evaluate
from .trial import TrialResult, run_trial
from .yaml_loader import ConfigFile, load_config, load_config_file

__all__ = ["ExperimentConfig", "TrajectoryConfig", "config_hash", "ConfigFile", "load_config",
           "load_config_file", "build_reference", "build_costs", "build_ocp", "build_controller",
           "build_plant", "TrialResult", "run_trial", "EvaluationResult", "evaluate", "compare"]
