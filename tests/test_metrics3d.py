"""Sweep metrics in 3D (warp_impact/metrics.py): known answers on hand-made states (a sphere lattice flattened
into a lattice ellipsoid on a wall in a rotated frame, its mirrored half and quarter), the mass-weighted
percentile, a run's quarter model against its full model, and (slow) issue 19's sphere on a wall in 3D against
axisymmetry.

Bounds: rel 1e-12 compares a metric with the value the construction gives (round-off of the rotation); the
others say where they come from."""

import json
import math

import numpy as np
import pytest

from warp_impact.metrics import Snapshot, coating_metrics, directions, impact_normal, mass_percentile
from warp_impact.scene import parse_scene_text

UM = 1e-6
S = 1.0 * UM  # spacing
R = 3.0 * UM  # sphere radius: 6 particles across

SCENE3 = """
[scene]
name = "m3"
geometry = "3d"
end_time = {end_time}
precision = "float64"
device = "cpu"

[physics]
strength = true
thermal = false
contact = "auto"

[[material]]
library = "copper_ofhc"

[[body]]
name = "p"
material = "copper_ofhc"
method = "sph"
shape = {{ type = "sphere", center = {center}, radius = {radius} }}
spacing = {spacing}
velocity = {velocity}

[[boundary]]
type = "rigid_wall"
point = [0.0, 0.0, 0.0]
normal = {normal}
"""

PLANE = '\n[[boundary]]\ntype = "symmetry"\npoint = [0.0, 0.0, 0.0]\nnormal = {}\n'


def scene3(center, velocity, normal, planes=(), radius=R, spacing=S, end_time=1e-9):
    text = SCENE3.format(center=json.dumps(list(center)), velocity=json.dumps(list(velocity)),
                         normal=json.dumps(list(normal)), radius=radius, spacing=spacing, end_time=end_time)
    return parse_scene_text(text + "".join(PLANE.format(json.dumps(list(q))) for q in planes), "<m3>")


def rotation(seed=3):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def sphere_offsets():
    """A lattice sphere of radius R, spacing S, centred with an even count across (as geometry.py fills one):
    offsets (n, 3) in local (n, t, b) coordinates."""
    k = (np.arange(-3, 3) + 0.5) * S
    o = np.stack(np.meshgrid(k, k, k, indexing="ij"), axis=-1).reshape(-1, 3)
    return o[np.linalg.norm(o, axis=1) < R]


SCALE = np.array([0.3, 3.0, 2.5])  # the splat: the sphere lattice scaled along (n, t, b)
SHIFT = 0.5 * S + 0.3 * 2.5 * S     # its lowest layer's lower side on the wall


def states(Q, keep=None, sym_t=False):
    """Start (the sphere above the wall) and end (the lattice ellipsoid on it) snapshots in the frame Q (columns:
    n, t, b); ``keep``: the particles of a half / quarter model (a mask on the offsets), their mass and momentum
    the model's share (momentum with the b component a half model's part carries). Temperatures: distinct but
    for the mirror images (the same at +-b, and at +-t with ``sym_t``), hottest in the top layer."""
    o = sphere_offsets()
    n_all = len(o)
    keep = np.ones(n_all, bool) if keep is None else keep
    o = o[keep]
    start_l = o + [R + 1.0 * UM, 0.0, 0.0]
    end_l = o * SCALE + [SHIFT, 0.0, 0.0]
    tt = np.abs(o[:, 1]) if sym_t else o[:, 1] + 3 * UM
    T = 300.0 + 100.0 * (o[:, 0] + 3 * UM) / UM + 10.0 * tt / UM + 1.0 * np.abs(o[:, 2]) / UM
    T[o[:, 0] > 2 * S] += 1500.0
    M = 1e-12 * keep.sum() / n_all  # the model's mass (the full body: 1e-12 kg)
    v_start, v_end = np.array([-300.0, 100.0, 0.0]), np.array([40.0, 10.0, 0.0])
    extra = np.array([0.0, 0.0, 5.0]) if keep.sum() < n_all else 0.0  # the half's b momentum (its image's cancels)

    def snap(xl, v):
        x = xl @ Q.T
        m = np.full(len(x), M / len(x))
        return Snapshot(x, np.full(len(x), 0.5 * S), np.zeros(len(x), int), x.copy(), T.copy(), np.zeros(len(x), int),
                        np.array([M]), (M * Q @ (v + extra))[None, :], m)
    return snap(start_l, v_start), snap(end_l, v_end), T, o


SUMMARY = {"bodies": {"p": {"peak_temperature": 2500.0}}, "energy_error": -0.1, "wall_time_s": 2.0}


def test_directions_of_an_oblique_and_a_normal_impact():
    """t along the tangential approach velocity (the plane of incidence), b = n x t; a normal impact takes the
    axis least aligned with n; plane strain: perp(n), no b."""
    Q = rotation()
    sc = scene3(Q @ [R + UM, 0, 0], Q @ [-300.0, 100.0, 0.0], Q[:, 0])
    n = impact_normal(sc, "p", None)
    t, b = directions(sc, "p", None, n)
    np.testing.assert_allclose(np.c_[n, t, b], Q, atol=1e-15)  # round-off of unit vectors
    sc = scene3([R + UM, 0, 0], [-500.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    t, b = directions(sc, "p", None, np.array([1.0, 0.0, 0.0]))
    assert t.tolist() == [0.0, 1.0, 0.0] and b.tolist() == [0.0, 0.0, 1.0]


def test_a_flattened_sphere_lattice_in_a_rotated_frame():
    """The sphere lattice (6 across) scaled by (0.3, 3, 2.5) along (n, t, b) onto a wall whose normal is a
    random direction: widths are 2 (max offset) scale + spacing (pad S / 2 each side), the contact patch is the
    lowest layer (offsets up to 1.5 S across), the rebound the end velocity along n."""
    Q = rotation()
    sc = scene3(Q @ [R + UM, 0, 0], Q @ [-300.0, 100.0, 0.0], Q[:, 0])
    start, end, T, o = states(Q)
    m = coating_metrics(sc, start, end, SUMMARY, "p")
    w0 = 2 * 2.5 * S + S  # 6 S along t and b
    assert m["flattening_ratio"] == pytest.approx((2 * 2.5 * 3.0 * S + S) / w0, rel=1e-12)
    assert m["flattening_ratio_across"] == pytest.approx((2 * 2.5 * 2.5 * S + S) / w0, rel=1e-12)
    assert m["jet_length"] == pytest.approx(0.5 * (2 * 1.5 * 3.0 * S + S - w0), rel=1e-12)
    assert m["jet_length_across"] == pytest.approx(0.5 * (2 * 1.5 * 2.5 * S + S - w0), rel=1e-12)
    assert m["rebound_velocity"] == pytest.approx(40.0, rel=1e-12)
    assert math.isnan(m["crater_depth"]) and math.isnan(m["peak_temperature_substrate"])
    # interface: the layers within a spacing of the wall (centres at 0.5 S and 0.8 S; the next at 1.1 S)
    assert m["peak_temperature_interface"] == T[o[:, 0] < -1.0 * S].max()
    # equal masses, each value twice (+-b): the distinct values' distribution function is numpy's linear
    # interpolation of the empirical one (method 4, p_k = k / n) over the distinct values
    vals, counts = np.unique(T, return_counts=True)
    assert (counts == 2).all()
    assert m["temperature_p99_particle"] == pytest.approx(
        np.percentile(vals, 99, method="interpolated_inverted_cdf"), rel=1e-12)
    assert m["peak_temperature_particle"] == 2500.0 and m["energy_error"] == -0.1


def test_a_mirrored_half_and_quarter_report_the_full_body():
    """The half model of the oblique impact (cut by its plane of incidence, the plane b = 0) and the quarter
    model of a normal impact (cut by t = 0 and b = 0) with their symmetry planes give the full body's metrics:
    extents with the images, the full velocity (the half's b momentum cancels with its image's), and the
    same mass-weighted percentile (each image has its original's temperature and mass)."""
    Q = rotation()
    o = sphere_offsets()
    full = coating_metrics(scene3(Q @ [R + UM, 0, 0], Q @ [-300.0, 100.0, 0.0], Q[:, 0]), *states(Q)[:2],
                           SUMMARY, "p")
    half_scene = scene3(Q @ [R + UM, 0, 0], Q @ [-300.0, 100.0, 0.0], Q[:, 0], planes=[Q[:, 2]])
    half = coating_metrics(half_scene, *states(Q, o[:, 2] > 0)[:2], SUMMARY, "p")
    for k, v in full.items():
        assert half[k] == pytest.approx(v, rel=1e-12, nan_ok=True), k
    # the quarter of a normal impact: full and quarter in the frame of the axes (t = y, b = z)
    I3 = np.eye(3)
    normal = scene3([R + UM, 0, 0], [-500.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    quarter_scene = scene3([R + UM, 0, 0], [-500.0, 0.0, 0.0], [1.0, 0.0, 0.0], planes=[[0, 1.0, 0], [0, 0, 1.0]])
    f = coating_metrics(normal, *states(I3, sym_t=True)[:2], SUMMARY, "p")
    q = coating_metrics(quarter_scene, *states(I3, (o[:, 1] > 0) & (o[:, 2] > 0), sym_t=True)[:2], SUMMARY, "p")
    for k, v in f.items():
        assert q[k] == pytest.approx(v, rel=1e-12, nan_ok=True), k
    assert q["flattening_ratio"] == pytest.approx((2 * 2.5 * 3.0 + 1) / 6, rel=1e-12)
    # without its plane the half is a half: its width across the plane of incidence is the half's
    cut = coating_metrics(scene3(Q @ [R + UM, 0, 0], Q @ [-300.0, 100.0, 0.0], Q[:, 0]),
                          *states(Q, o[:, 2] > 0)[:2], SUMMARY, "p")
    assert cut["flattening_ratio_across"] == pytest.approx((2.5 * (2.5 - 0.5) + 1) / (2.5 - 0.5 + 1), rel=1e-12)


SUBSTRATE3 = """
[scene]
name = "m3s"
geometry = "3d"
end_time = 1e-9
precision = "float64"
device = "cpu"

[physics]
contact = "off"

[[material]]
library = "copper_ofhc"

[[body]]
name = "p"
material = "copper_ofhc"
method = "sph"
shape = {{ type = "sphere", center = {center}, radius = 3e-6 }}
spacing = 1e-6
velocity = {velocity}

[[body]]
name = "s"
material = "copper_ofhc"
method = "sph"
shape = {{ type = "box", origin = [-4e-6, -8e-6, -8e-6], size = [4e-6, 16e-6, 16e-6] }}
spacing = 1e-6
"""


def test_a_crater_in_a_substrate_with_a_given_normal_and_its_mirrored_half():
    """The flattened lattice pressed a depth d into a lattice substrate (its surface under the splat moved
    down by d), in a rotated frame, an oblique approach; [metrics] normal gives the substrate's normal (without
    it the normal would be the approach direction). Crater depth d, the splat's widths as on a wall, the
    interface layer's peak (the substrate's surface under the splat counts, its depths do not), the rebound
    relative to the substrate; the half model (cut by the plane of incidence) gives the same figures."""
    Q = rotation(5)
    d = 0.7 * S
    k = (np.arange(-8, 8) + 0.5) * S
    sub0 = np.stack(np.meshgrid((np.arange(-4, 0) + 0.5) * S, k, k, indexing="ij"), axis=-1).reshape(-1, 3)
    sub1 = sub0.copy()
    sub1[(np.abs(sub0[:, 1]) < 5 * S) & (np.abs(sub0[:, 2]) < 5 * S), 0] -= d
    ts = np.full(len(sub0), 300.0)
    surface = (sub0[:, 0] == -0.5 * S) & (np.abs(sub0[:, 1]) == 1.5 * S) & (np.abs(sub0[:, 2]) == 1.5 * S)
    ts[surface] = 1111.0  # under the splat, a spacing from its lowest layer: counts
    ts[(sub0[:, 0] == -3.5 * S) & (np.abs(sub0[:, 2]) == 0.5 * S)] = 3333.0  # deep: does not count
    out = {}
    o = sphere_offsets()
    for name, planes in (("full", []), ("half", [Q[:, 2]])):
        keep_s = sub0[:, 2] > 0 if planes else np.ones(len(sub0), bool)
        start_p, end_p, tp, _ = states(Q, o[:, 2] > 0 if planes else None)
        frac = 0.5 if planes else 1.0
        snaps = []
        for sp, xs in ((start_p, sub0), (end_p, sub1)):
            xp = sp.x - (d * Q[:, 0] if sp is end_p else 0.0)
            x = np.concatenate([xp, xs[keep_s] @ Q.T])
            body = np.r_[np.zeros(len(xp), int), np.ones(keep_s.sum(), int)]
            T = np.r_[tp, ts[keep_s]]
            ms = 50e-12 * frac
            mom = np.stack([sp.momentum[0], ms * Q @ ([-10.0, 0.0, 0.0] if sp is end_p else [0.0, 0.0, 0.0])])
            hot_m = np.r_[sp.hot_m, np.full(keep_s.sum(), ms / keep_s.sum())]
            snaps.append(Snapshot(x, np.full(len(x), 0.5 * S), body, x.copy(), T, body, np.array([sp.mass[0], ms]),
                                  mom, hot_m))
        text = SUBSTRATE3.format(center=json.dumps(list(Q @ [R + UM, 0, 0])),
                                 velocity=json.dumps(list(Q @ [-300.0, 100.0, 0.0])))
        sc = parse_scene_text(text + "".join(PLANE.format(json.dumps(list(q))) for q in planes), "<m3s>")
        summary = {"bodies": {"p": {"peak_temperature": 2500.0}, "s": {"peak_temperature": 3333.0}},
                   "energy_error": -0.1, "wall_time_s": 2.0}
        out[name] = coating_metrics(sc, *snaps, summary, "p", "s", normal=Q[:, 0])
    m = out["full"]
    assert m["crater_depth"] == pytest.approx(d, rel=1e-12)
    assert m["flattening_ratio"] == pytest.approx((2 * 2.5 * 3.0 + 1) / 6, rel=1e-12)
    assert m["flattening_ratio_across"] == pytest.approx((2 * 2.5 * 2.5 + 1) / 6, rel=1e-12)
    assert m["rebound_velocity"] == pytest.approx(50.0, rel=1e-12)  # 40 - (-10) along n
    assert m["peak_temperature_interface"] == 1111.0 and m["peak_temperature_substrate"] == 3333.0
    assert np.dot(impact_normal(sc, "p", "s"), Q[:, 0]) < 0.99  # without [metrics] normal: the approach direction
    for k, v in m.items():
        assert out["half"][k] == pytest.approx(v, rel=1e-12, nan_ok=True), k


def test_mass_weighted_percentile():
    """The distribution function at the distinct values, linear between them: known answers, and the same figure
    for a model and for its mirror images (equal values merge)."""
    assert mass_percentile(np.array([300.0, 1000.0]), np.array([0.98, 0.02])) == pytest.approx(650.0, rel=1e-12)
    assert mass_percentile(np.array([300.0, 1000.0]), np.array([0.98, 0.02]), 0.5) == 300.0  # below F(t_1)
    t = np.arange(1.0, 101.0)
    assert mass_percentile(t, None) == pytest.approx(99.0, rel=1e-12)  # F(t_i) = i / 100
    rng = np.random.default_rng(1)
    t, m = rng.uniform(300, 1300, 50), rng.uniform(1, 2, 50)
    assert mass_percentile(np.r_[t, t, t, t], np.r_[m, m, m, m]) == pytest.approx(mass_percentile(t, m), rel=1e-12)
    assert math.isnan(mass_percentile(np.array([]), None))


def test_a_quarter_sphere_on_a_wall_gives_the_full_sphere_metrics(tmp_path, device):
    """A run: a copper sphere (8 across) at 300 m/s on a wall, as a full 3D model and as a quarter model on two
    symmetry planes: the quarter's metrics are the full model's (its images are the full model's particles; the
    same sums in another order: round-off carried through the run)."""
    from test_metrics import run_with_metrics

    out = {}
    for name, planes in (("full", ()), ("quarter", ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0]))):
        sc = scene3([1e-6, 0.0, 0.0], [-300.0, 0.0, 0.0], [1.0, 0.0, 0.0], planes=planes, radius=1e-6,
                    spacing=0.25e-6, end_time=2.5e-9)
        s, out[name] = run_with_metrics(sc, tmp_path / name, device, "p")
        out[name]["particles"] = s["counts"]["particles"]
    f, q = out["full"], out["quarter"]
    assert f["particles"] == 4 * q["particles"]
    assert f["flattening_ratio"] > 1.05 and f["jet_length"] > 0.0  # it did flatten at the wall
    assert f["flattening_ratio"] == pytest.approx(f["flattening_ratio_across"], rel=1e-9)  # y and z alike
    for k in ("flattening_ratio", "flattening_ratio_across", "jet_length", "jet_length_across",
              "rebound_velocity", "peak_temperature_interface", "temperature_p99_particle"):
        assert q[k] == pytest.approx(f[k], rel=1e-9), k


def sphere_wall_tool():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "sphere_wall_3d.py"
    spec = importlib.util.spec_from_file_location("sphere_wall_3d", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# Measured on the 2-core CPU (tools/sphere_wall_3d.py --across 12; docs/validation/sphere_wall_3d.md)
MEASURED_12 = ("missed: flattening ratio 1.6417 (3D quarter, 1802 particles) against 1.5748 (axisymmetric, 224), "
               "+4.2 %; 99th-percentile temperature 702.6 K against 763.9 K, -8.0 % (peak 827.4 K against 849.7 K); "
               "the final heights agree to -1.0 %, the mass-mean temperatures to -1.2 %. The flattening is the jet "
               "sheet's reach on the wall (its edge particles part in 3D, rings cannot: likely), and the "
               "axisymmetric percentile rests on 2 rim rings (docs/validation/sphere_wall_3d.md)")


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError, reason=MEASURED_12)
def test_sphere_on_a_wall_against_axisymmetry():
    """Issue 19: a copper sphere (5 um, 300 K) on a rigid wall at 300 m/s, 12 particles across the radius,
    plastic heating on, adiabatic: the 3D quarter model (scenarios/sphere_wall_3d.toml) within 2 % of the
    axisymmetric run (scenarios/sphere_wall_axi.toml) in flattening ratio and mass-weighted 99th-percentile
    temperature (the criterion is the issue's)."""
    r = sphere_wall_tool().compare(12, "cpu")
    print(json.dumps(r))
    assert r["3d"]["status"] == "completed" and r["axi"]["status"] == "completed"
    assert r["3d"]["particles"] * 4 > 7000  # the quarter of a 12-across sphere
    for k in ("flattening_ratio", "flattening_ratio_across", "temperature_p99_particle"):
        assert abs(r["ratio"][k] - 1.0) < 0.02, (k, r["axi"][k], r["3d"][k])
