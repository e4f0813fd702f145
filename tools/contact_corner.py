"""Punch pressed edge-first and corner-first into a block: the corner rule vs Johnson's original treatment.

    python tools/contact_corner.py [--device cpu] [--png docs/punch_corner.png]

Both bodies are Wilkins meshes (elastic-perfectly plastic steel, Y = 0.5 GPa, plane strain, spacing
0.25 mm); the punch moves at 100 m/s into the block for 1 us. For each case: the deepest boundary node
of either body inside the other, in spacings, sampled at 10 stops (JSON). Cases: the default
symmetric two-pass contact, and a single pass with the block as master (where the corner rule matters:
the punch's corner, sitting over a master node, projects onto neither neighbouring segment in
Johnson's rule). The PNG shows the corner-first single-pass case with each rule.
"""

import argparse
import json
import time

SPACING = 0.25e-3


def builder(mode, corner, master):
    """The punch (edge-first: a rectangle of quads; corner-first: a square on its corner, of triangles) over the
    block, a warp_impact.Scene; corner, master: the [[contact]] keys ("" master: the symmetric two passes)."""
    import warp_impact as wi

    if mode == "edge":
        shape, mesh = {"type": "rectangle", "origin": [-1e-3, 0.0], "size": [2e-3, 1.5e-3]}, "quad"
    else:
        shape = {"type": "polygon", "vertices": [[0.0, 0.0], [1e-3, 1e-3], [0.0, 2e-3], [-1e-3, 1e-3]]}
        mesh = "triangle"
    s = wi.Scene(f"punch_{mode}_{corner}", geometry="plane_strain", end_time=1e-6, precision="float64", device="auto")
    s.physics(strength=True)
    s.output(dir="out/punch")
    s.material("steel", source="round numbers of a steel", density=7800.0, shear_modulus=80.0e9,
               eos={"type": "linear", "bulk_modulus": 160.0e9},
               strength={"type": "perfectly_plastic", "yield_stress": 0.5e9})
    s.body("punch", material="steel", method="wilkins", mesh=mesh, shape=shape, spacing=SPACING, velocity=[0.0, -100.0])
    s.body("block", material="steel", method="wilkins", spacing=SPACING,
           shape={"type": "rectangle", "origin": [-4e-3, -2e-3], "size": [8e-3, 2e-3]})
    return s.contact(["punch", "block"], corner=corner, master=master)


def scene(mode, corner, master):
    return builder(mode, corner, master).resolved()


def run(mode, corner, master, device):
    from warp_impact.contact import max_mesh_penetration
    from warp_impact.solver import Solver

    sc = scene(mode, corner, master)
    s = Solver(sc, device=device)
    s.prime()
    t0 = time.perf_counter()
    worst = 0.0
    for k in range(1, 11):
        s.advance_to(sc.scene.end_time * k / 10)
        worst = max(worst, max_mesh_penetration(s))
    return s, {"mode": mode, "corner": corner, "master": master or "(symmetric)",
               "max_penetration_spacings": worst / SPACING, "steps": s.steps(),
               "wall_s": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--png", default="")
    a = ap.parse_args(argv)
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING

    rows, shown = [], {}
    for master in ("", "block"):
        for mode in ("edge", "corner"):
            for corner in ("study", "johnson"):
                s, row = run(mode, corner, master, a.device)
                rows.append(row)
                if master and mode == "corner":
                    shown[corner] = (s.mesh.x.numpy(), s.mesh.connectivity, s.mesh.node_body.numpy(), row)
    print(json.dumps({"device": a.device, "spacing_m": SPACING, "cases": rows}, indent=1))
    if a.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.collections import PolyCollection

        fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
        for ax, corner in zip(axes, ("study", "johnson")):
            x, (cs, cn), nb, row = shown[corner]
            polys = [x[cn[cs[c]:cs[c + 1]]] * 1e3 for c in range(len(cs) - 1)]
            owner = nb[cn[cs[:-1]]]
            ax.add_collection(PolyCollection(polys, facecolors=["tab:orange" if o == 0 else "tab:blue" for o in owner],
                                             edgecolors="k", linewidths=0.2, alpha=0.7))
            ax.set_xlim(-2.0, 2.0)
            ax.set_ylim(-1.5, 1.5)
            ax.set_aspect("equal")
            ax.set_title(f'corner = "{corner}": deepest node {row["max_penetration_spacings"]:.2f} spacings')
            ax.set_xlabel("x (mm)")
        axes[0].set_ylabel("y (mm)")
        fig.suptitle("Corner-first punch, one pass (block = master), t = 1 us")
        fig.savefig(a.png, dpi=120, bbox_inches="tight")


if __name__ == "__main__":
    main()
