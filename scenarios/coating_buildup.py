"""The coating of scenarios/coating_buildup.toml: run it and draw the deposit.

    python scenarios/coating_buildup.py [--scene FILE] [--device cpu] [--out DIR] [--set K=V ...]

Runs the scene (its [[stream]] of particles, warp_impact/buildup.py), prints the summary's deposit numbers as
JSON (thickness, porosity, bonded fraction, energy and momentum errors, the dissipation, the hottest particle)
and writes OUT/deposit.png: the final deposit (each element at its place, the particles coloured by the highest
temperature they reached, unbonded particles outlined, the substrate grey) over the porosity grid's coated
width, and the thickness profile of the porosity count's columns; and OUT/energy.png: the energy balance over
time from history.csv (the energy the particles brought in so far, kinetic, internal of which plastic work,
the contact's and the walls' dissipation, and what is left unaccounted).
"""

import argparse
import json
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True

HERE = Path(__file__).resolve().parent


def end_probe(store: dict):
    """A run_scene probe that keeps, at the end, every element's centre, half size, body and the particles'
    peak temperatures (host copies)."""
    from warp_impact.buildup import _elements

    def probe(solver, when):
        if when != "end":
            return
        x, h, b = _elements(solver)
        n = solver.p.n if solver.p is not None else 0
        peak = solver.p.peak_t.numpy() if n and solver.p.peak_t.shape[0] else np.zeros(n)
        store.update(x=x, half=h, body=b, n_particles=n, peak=peak, names=list(solver.body_names))
    return probe


def numbers(summary: dict) -> dict:
    st = summary["stream"]
    dep = st["deposit"]
    return {"particles": st["count"], "inserted": st["inserted"], "steps": summary["steps"],
            "wall_time_s": summary["wall_time_s"], "energy_error": summary["energy_error"],
            "momentum_error": summary["momentum_error"], "inserted_energy_J_per_m": st["inserted_energy"],
            "bonded_fraction": st["bonded_fraction"], "deposited_fraction": st["deposited_fraction"],
            "porosity": dep["porosity"], "porosity_cell_m": dep["grid"]["cell"],
            "thickness_mean_m": dep["thickness_mean"], "thickness_max_m": dep["thickness_max"],
            "coated_fraction": dep["coated_fraction"],
            **({"dissipation_contact_J_per_m": summary["dissipation"]["contact"],
                "dissipation_walls_J_per_m": summary["dissipation"]["walls"]} if "dissipation" in summary else {}),
            "pairs": st.get("pairs"),
            "peak_temperature_max_K": max(p["peak_temperature"] for p in st["particles"]),
            "peak_temperature_mean_K": float(np.mean([p["peak_temperature"] for p in st["particles"]]))}


def figure(summary: dict, end: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    st = summary["stream"]
    dep = st["deposit"]
    g = dep["grid"]
    names = end["names"]
    stream = {p["name"]: p for p in st["particles"]}
    is_p = np.array([names[b] in stream for b in end["body"]])
    n = end["n_particles"]
    temp = np.full(len(is_p), np.nan)
    temp[:n] = end["peak"]
    unb = np.array([names[b] in stream and not stream[names[b]]["bonded"] for b in end["body"]])
    x, h = end["x"] * 1e6, end["half"] * 1e6
    fig, ax = plt.subplots(2, 1, figsize=(11, 7.5), gridspec_kw={"height_ratios": [3, 1]})
    sub = ~is_p
    ax[0].add_collection(EllipseCollection(2 * h[sub], 2 * h[sub], 0, units="xy", offsets=x[sub],
                                           transOffset=ax[0].transData, facecolors="0.75", edgecolors="none"))
    col = EllipseCollection(2 * h[is_p], 2 * h[is_p], 0, units="xy", offsets=x[is_p], transOffset=ax[0].transData,
                            cmap="inferno", edgecolors=np.where(unb[is_p, None], [[0, 0.6, 1, 1]], [[0, 0, 0, 0]]),
                            linewidths=0.6)
    col.set_array(temp[is_p])
    ax[0].add_collection(col)
    fig.colorbar(col, ax=ax[0], label="highest temperature reached (K)")
    x0, x1 = g["x_range"]
    y_lo = g.get("y_min", g["y0"]) * 1e6
    y_hi = float(np.max(x[is_p, 1] + h[is_p], initial=y_lo))
    ax[0].set(xlim=(x0 * 1e6 - 10, x1 * 1e6 + 10), ylim=(y_lo - 8, y_hi + 3), aspect="equal", ylabel="y (um)",
              title=(f"{summary['scene']}: {st['inserted']} particles, t = {summary['end_time'] * 1e9:.0f} ns: "
                     f"porosity {dep['porosity']:.3f}, bonded {st['bonded_fraction']:.2f}, energy error "
                     f"{summary['energy_error']:+.3f}\n(substrate grey; blue outline: particle not bonded; dashed: "
                     "the coated width)"))
    ax[0].axvline(x0 * 1e6, c="0.4", lw=0.6, ls="--")
    ax[0].axvline(x1 * 1e6, c="0.4", lw=0.6, ls="--")
    xc = x0 + (np.arange(g["columns"]) + 0.5) * g["cell"]
    ax[1].step(xc * 1e6, np.asarray(dep["thickness"]) * 1e6, where="mid")
    ax[1].axhline(dep["thickness_mean"] * 1e6, c="k", lw=0.8, ls="--",
                  label=f"mean {dep['thickness_mean'] * 1e6:.1f} um")
    ax[1].set(xlabel="x (um)", ylabel="thickness (um)", xlim=ax[0].get_xlim())  # not shared: the deposit's
    ax[0].set_xlabel("x (um)")  # equal aspect shrinks its box, and shared ticks would then misread its x
    ax[1].legend(loc="upper right")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def energy_figure(summary: dict, history: Path, path: Path) -> Path:
    """The energy balance over time (history.csv rows, J per m of depth): what the particles brought in so far
    (each particle's kinetic + internal energy at its insertion, summary.json stream.particles' "energy"), the
    kinetic and internal energy (and the plastic work within the latter), the named losses of [output]
    dissipation, and the rest: brought in - (kinetic + internal + losses), energy_error's numerator."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(history) as f:
        rows = list(csv.DictReader(f))
    col = {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if "." not in k}
    t = col["time"]
    parts = summary["stream"]["particles"]
    base = col["total"][0] - sum(p["energy"] for p in parts if p["time"] <= t[0])  # the scene's bodies at t = 0
    brought = base + np.array([sum(p["energy"] for p in parts if p["time"] <= ti) for ti in t])
    dc = col.get("dissipated_contact", np.zeros_like(t))
    dw = col.get("dissipated_walls", np.zeros_like(t))
    fig, ax = plt.subplots(figsize=(9, 5))
    ax.plot(t * 1e9, brought, "k", lw=2, label="brought in (kinetic + internal at insertion)")
    ax.stackplot(t * 1e9, col["kinetic"], col["internal"] - col["plastic_work"], col["plastic_work"], dc, dw,
                 labels=["kinetic", "internal (elastic, viscous heat)", "plastic work", "dissipated: contact passes",
                         "dissipated: walls"], colors=["#4c72b0", "#8fb2d9", "#dd8452", "#c44e52", "#937860"],
                 alpha=0.85)
    rest = brought - (col["total"] + dc + dw)
    ax.plot(t * 1e9, rest, "m--", lw=1.2, label="unaccounted (brought in - the rest)")
    ax.set(xlabel="t (ns)", ylabel="energy (J per m of depth)",
           title=f"{summary['scene']}: energy_error {summary['energy_error']:+.4f} (the ledger's losses counted)")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(HERE / "coating_buildup.toml"))
    ap.add_argument("--device", default="")
    ap.add_argument("--out", default="out/coating_buildup")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    a = ap.parse_args(argv)
    from warp_impact.runner import run_scene
    from warp_impact.scene import load_scene

    sets = a.overrides + ([f'scene.device="{a.device}"'] if a.device else [])
    scene = load_scene(a.scene, sets)
    end = {}
    summary = run_scene(scene, a.out, force=True, progress=False, probe=end_probe(end))
    print(json.dumps(numbers(summary), indent=1))
    print(figure(summary, end, Path(a.out) / "deposit.png"))
    print(energy_figure(summary, Path(a.out) / "history.csv", Path(a.out) / "energy.png"))


if __name__ == "__main__":
    main()
