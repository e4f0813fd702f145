"""warp_impact: high-velocity impact of heated solids, corrected SPH and Wilkins on NVIDIA Warp.

``warp_impact.Scene`` builds or reads a scene, ``warp_impact.run`` runs one and returns a ``Result``
(docs/api.md). They are imported on first use: ``import warp_impact`` does not import Warp.
"""

__version__ = "0.1.0"

__all__ = ["Scene", "run", "Result", "BodyState", "SceneError", "__version__"]


def __getattr__(name):
    if name in ("Scene", "run", "Result", "BodyState"):
        from . import api

        return getattr(api, name)
    if name == "SceneError":
        from .scene import SceneError

        return SceneError
    raise AttributeError(f"module 'warp_impact' has no attribute {name!r}")
