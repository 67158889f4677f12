"""usd-autorig: rigs humanoid USD characters with the raycast method of Lopez & Poirel (2013)."""

from .errors import AutoRigError, InputError, NotHumanoidError, RigFailure, UsageError

__version__ = "0.1.0"

from . import autorigapi as _autorigapi  # noqa: E402  (after __version__, which the writer records)

# Before any stage is opened, so that USD's schema registry, built once on first use, knows AutoRigAPI.
_autorigapi.register()

__all__ = [
    "AutoRigError",
    "InputError",
    "NotHumanoidError",
    "RigFailure",
    "UsageError",
    "rig",
    "rig_file",
    "Rig",
    "RigOptions",
    "__version__",
]


def __getattr__(name):
    # The pipeline pulls in every stage; load it on first use so `import usd_autorig.read` stays light.
    if name in ("rig", "rig_file", "Rig", "RigOptions"):
        from . import pipeline

        return getattr(pipeline, name)
    raise AttributeError(name)
