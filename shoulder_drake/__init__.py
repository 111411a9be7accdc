"""shoulder-drake: a Drake-based musculoskeletal simulator of the human shoulder.

The study's entry points are importable from the package (loaded on first use, so ``import shoulder_drake``
stays light): :class:`Scenario`, :func:`study_scenarios`, :func:`load_scenarios` (a TOML file),
:func:`run_scenario`, :func:`run_study`, :func:`build_scenario_diagram`, :func:`build_model`.

>>> import shoulder_drake
>>> shoulder_drake.Scenario.from_name("ssp+rev").reverse
True
"""

__version__ = "0.1.0"

_LAZY = {
    "Scenario": "scenario", "ScenarioError": "scenario", "study_scenarios": "scenario", "load_scenarios": "scenario",
    "run_scenario": "study", "run_study": "study", "build_scenario_diagram": "diagram", "build_model": "model",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
