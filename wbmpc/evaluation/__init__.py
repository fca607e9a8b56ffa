"""The batch tool: configs, builders, trials, executors, records, evaluation, reports, benchmarks.

Only this layer (and the CLI above it) reads configs, catches broadly, or imports pandas,
matplotlib or click. Its names are imported on first use, so that a module of it that needs
none of pandas (the YAML loader, the schema) loads without it.
"""

from importlib import import_module

#: Name -> the module of this package that defines it.
_WHERE = {
    "build_controller": "builders", "build_costs": "builders", "build_ocp": "builders",
    "build_plant": "builders", "build_reference": "builders",
    "ExperimentConfig": "config", "TrajectoryConfig": "config", "config_hash": "config",
    "EvaluationResult": "evaluate", "compare": "evaluate", "evaluate": "evaluate",
    "TrialResult": "trial", "run_trial": "trial",
    "ConfigFile": "yaml_loader", "load_config": "yaml_loader", "load_config_file": "yaml_loader",
}


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ExperimentConfig", "TrajectoryConfig", "config_hash", "ConfigFile", "load_config",
           "load_config_file", "build_reference", "build_costs", "build_ocp", "build_controller",
           "build_plant", "TrialResult", "run_trial", "EvaluationResult", "evaluate", "compare"]
