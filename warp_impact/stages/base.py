"""What a stage is, and launches whose arguments are bound by name.

A stage is one effect of the step (SPH strain and stress, Wilkins cells, contact, ...): a small class that
says when the run needs it (``needed(solver)``: from the scene's features and what the solver built),
allocates what it uses in ``__init__``, and launches its kernels in ``launch()``. The step is the ordered
list of the stages a scene needs (warp_impact/stages/__init__.py); an effect the scene does not call for is
not in the list, so it allocates and launches nothing.

Kernel arguments are bound by name (``launch``): each parameter of the kernel is looked up in the named
values given, then in the sources (dataclasses such as Particles, MeshCells, the clock, a stage's params),
never by position, so a kernel may gain or reorder parameters without touching its callers.
"""

from __future__ import annotations

import warp as wp

_MISSING = object()


def kernel_args(kernel, sources, named) -> list:
    """The kernel's arguments in its order, each taken by its parameter's name from ``named`` or else from
    the first source that has an attribute of that name. A name found in no source, or in two sources as
    different objects, is an error (a stage binding the wrong array would silently corrupt the step)."""
    out = []
    for arg in kernel.adj.args:
        name = arg.label
        if name in named:
            out.append(named[name])
            continue
        found = [v for v in (getattr(s, name, _MISSING) for s in sources) if v is not _MISSING]
        if not found:
            raise TypeError(f"kernel {kernel.key}: no value for parameter {name!r} in "
                            f"{', '.join(type(s).__name__ for s in sources)}")
        if any(f is not found[0] for f in found[1:]):
            raise TypeError(f"kernel {kernel.key}: parameter {name!r} is ambiguous among "
                            f"{', '.join(type(s).__name__ for s in sources if hasattr(s, name))}")
        out.append(found[0])
    return out


def launch(kernel, dim, *sources, device, **named) -> None:
    """wp.launch with every argument bound by name (kernel_args)."""
    wp.launch(kernel, dim, inputs=kernel_args(kernel, sources, named), device=device)


class Stage:
    """One effect of the step. Subclasses set ``name``, implement ``needed`` and ``launch`` (and extend
    ``__init__`` for what they allocate); ``summary`` returns what the stage adds to summary.json (nothing by
    default). A stage whose ``inside`` names another is a hook: that stage launches it (``hooks``) at the point
    it documents, within its own launches."""

    name = "stage"
    inside = None  # a hook: the name of the stage that launches it at its hook point (not the step itself)

    def __init__(self, solver):
        self.s = solver  # the run's solver: its device, arrays (p, mesh), clocks and parameters
        self.hooks = []  # the hook stages this stage launches (build_step fills it)

    @staticmethod
    def needed(solver) -> bool:
        raise NotImplementedError

    def launch(self) -> None:
        raise NotImplementedError

    def summary(self, scene: int | None = None) -> dict:
        """What the stage adds to summary.json; scene=k: of scene k of a batch alone (its own names)."""
        return {}
