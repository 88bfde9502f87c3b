"""aif-sumo: an active inference model of a human driver, with emotion, co-simulated in SUMO.

The public Python API (``docs/api.md``): :class:`ActiveInferenceDriver`, a SUMO step listener
that drives vehicles of a simulation you run yourself.
"""

__version__ = "0.1.0"
__all__ = ["ActiveInferenceDriver", "__version__"]


def __getattr__(name: str):
    # imported on first use: it loads libsumo and the model's compiled kernels, which the
    # command line (`from . import __version__`) must not wait for
    if name == "ActiveInferenceDriver":
        from .cosim.runner import ActiveInferenceDriver

        return ActiveInferenceDriver
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
