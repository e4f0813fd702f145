"""The heat-conduction stage: its arrays (built once, only when conduction is on) and its launches.

Kernels and the discrete forms: kernels/thermal.py. The stage runs inside
the mechanical step, after the stress update (temperatures at t^n,
geometry at x^n): a limit pass, the substep count, then
``numerics.conduction_substeps`` substeps of which those beyond the count
return at once (a static launch list: the step stays a graph).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from . import geometry
from .kernels import thermal as kt
from .scene import SceneError, conductivity_scalar, conductivity_tensor
from .stages.base import launch
from .topology import MeshTopology


@dataclass
class ConductionArrays:
    """Device arrays of the conduction stage. Units SI; empty (size 0) where a method is absent."""

    props: wp.array  # vec2 per material: (conductivity W/(m K), specific heat J/(kg K)); a tensor's largest value
    kten: wp.array  # vec3 per material: (k_xx, k_xy, k_yy) (W/(m K)); empty when every conductivity is a scalar
    th_clock: wp.array  # float64 [TH_DT_MIN, TH_DT_SUB, TH_N_SUB] per scene (one, or a batch's)
    # particles
    flux: wp.array  # vec2: V q = -V k grad T (W m per unit depth, W m in axisymmetry)
    self_term: wp.array  # f . sum_j g_ij (W)
    grad: wp.array  # vec2: corrected grad T (K/m)
    t_prev: wp.array  # T at the start of the substep (K)
    p_fixed: wp.array  # prescribed temperature (K), 0 = free; empty without a fixed-temperature boundary
    # cells
    corner_nbr: wp.array  # int: cell across the face that starts at the corner, -1 on a free face
    corner_opp: wp.array  # int: that cell's corner of the face
    corner_g: wp.array  # face conductance (W/K)
    corner_w: wp.array  # vec2 non-orthogonal correction of the face flux (W m/K), in the corner's cell orientation
    cell_lsq: wp.array  # mat22 inverse least-squares matrix of the cell gradient (1/m^2)
    cell_grad: wp.array  # vec2 cell temperature gradient (K/m)
    centre: wp.array  # vec2d cell centroids at x^n (m)
    heat: wp.array  # conducted heat rate per cell (W)
    c_fixed: wp.array  # prescribed temperature (K), 0 = free; empty without a fixed-temperature boundary
    cell_active: wp.array  # int: 1 where a face of the cell conducts in this base step (local time steps; else empty)
    # heat across contacts, per contact point (warp_impact/contact.py's layout); empty without contact heat
    pair_g: wp.array  # vec2: conductances of the point's own contact facet to its feature, its overhang's (W/K)
    point_g: wp.array  # their sum plus the conductances of the facets touching the point's element (W/K)
    pair_q: wp.array  # vec2: heat rates across the point's own facet into its element, from each (W)
    point_q: wp.array  # net heat rate across contacts into the point's element (W)
    facet: wp.array  # vec2 per particle: offset from the particle to its contact facet (m), 0 = none


def in_region(region, pts: np.ndarray) -> np.ndarray:
    """Points inside (or on the edge of) a region Shape (rectangle, disk, polygon; 3D: box, sphere, cylinder)."""
    if region.type in ("box", "sphere", "cylinder"):
        return geometry.points_in_solid(region, pts)
    if region.type == "rectangle":
        (ox, oy), (lx, ly) = region.origin, region.size
        return (pts[:, 0] >= ox) & (pts[:, 0] <= ox + lx) & (pts[:, 1] >= oy) & (pts[:, 1] <= oy + ly)
    if region.type == "disk":
        return np.sum((pts - np.asarray(region.center)) ** 2, axis=1) <= region.radius * region.radius
    return geometry.points_in_polygon(pts, np.asarray(region.vertices, dtype=np.float64))


def region_temperatures(scene, entries, kind: str, body_index: dict, body: np.ndarray, pts: np.ndarray,
                        method: str) -> np.ndarray | None:
    """Per element the temperature of the last entry (a "fixed" [[boundary]] or an [[initial]]) whose region
    holds it (0 = none), or None if no entry applies to bodies of this method. An entry whose region holds no
    element of its body is a SceneError."""
    out = np.zeros(len(pts))
    any_b = False
    for i, b in enumerate(entries):
        if b.temperature is None or scene.body(b.body).method != method:
            continue
        inside = (body == body_index[b.body]) & in_region(b.region, pts)
        if not inside.any():
            what = "particle" if method == "sph" else "cell centroid"
            label = f'[[{kind}]] "{b.name}"' if b.name else f"[[{kind}]] #{i}"
            raise SceneError(f'{scene.source}: {label}: key "region": expected a region holding at least one '
                             f"{what} of body {b.body!r}, got none")
        out[inside] = b.temperature
        any_b = True
    return out if any_b else None


def fixed_temperatures(scene, body_index, body, pts, method):
    fixed = [b if b.type == "fixed" else dataclasses.replace(b, temperature=None) for b in scene.boundaries]
    return region_temperatures(scene, fixed, "boundary", body_index, body, pts, method)


def apply_initial_temperatures(scene, particles, mesh, body_index: dict) -> None:
    """[[initial]] regions: the elements inside start at the region's temperature (host, once, before the
    first step; peak temperatures follow)."""
    for sset, method in ((particles, "sph"), (mesh, "wilkins")):
        if sset is None:
            continue
        if method == "sph":
            body, pts = sset.body.numpy(), sset.x.numpy()
        else:
            body, pts = sset.cell_body.numpy(), sset.topology.centroids(sset.x.numpy(), "origin")
        t = region_temperatures(scene, scene.initial, "initial", body_index, body, pts, method)
        if t is None:
            continue
        tt = sset.temp.numpy()
        tt[t > 0] = t[t > 0]
        sset.temp.assign(tt)
        if sset.peak_t.shape[0]:
            wp.copy(sset.peak_t, sset.temp)


def _cell_centroids(cell_start, cell_nodes, x):
    """Cell centroids (the shoelace about the origin) of a mesh given by its arrays (tests, tools): a solver's
    mesh has them from mesh.topology."""
    return MeshTopology(cell_start, cell_nodes).centroids(x, "origin")


class ConductionStage:
    """Builds the arrays once and launches the stage; the fixed-temperature elements start at their value."""

    def __init__(self, scene, scalar, axisym: bool, device: str, particles, mesh, body_index: dict, contact=None,
                 n_scenes: int = 1, dim: int = 2):
        self.KT = kt.build_thermal(scalar, axisym, dim)
        # heat crosses contacts: what conduction reads of the contact stage (contact.py: ContactHeatLinks)
        self.c = contact.heat_links() if contact is not None else None
        self.n_max = int(scene.numerics.conduction_substeps)
        self.device = device
        self.n_scenes = n_scenes
        f = np.float64 if scalar == wp.float64 else np.float32
        props = np.array([(conductivity_scalar(m.thermal), m.thermal.specific_heat) if m.thermal else (0.0, 1.0)
                          for m in scene.materials], dtype=f)
        tens = [conductivity_tensor(m.thermal) for m in scene.materials]
        kten = np.array([t if t is not None else (k, 0.0, k) for t, (k, _) in zip(tens, props)], dtype=f) \
            if any(t is not None for t in tens) else np.zeros((0, 3), dtype=f)
        th = np.zeros((n_scenes, kt.N_TH_CLOCK))
        th[:, kt.TH_DT_MIN] = 1e30

        def zeros(dtype, n):
            return wp.zeros(n, dtype=dtype, device=device)

        def fixed(arr_t, body, pts, method):
            t = fixed_temperatures(scene, body_index, body, pts, method)
            if t is None:
                return zeros(scalar, 0)
            held = t > 0  # the held elements start at their prescribed temperature
            tt = arr_t.numpy()
            tt[held] = t[held]
            arr_t.assign(tt)
            return wp.array(t.astype(f), dtype=scalar, device=device)

        n_p = particles.n if particles else 0
        p_fixed = zeros(scalar, 0)
        if particles:
            p_fixed = fixed(particles.temp, particles.body.numpy(), particles.x.numpy(), "sph")
            if particles.peak_t.shape[0]:
                wp.copy(particles.peak_t, particles.temp)
        n_c = mesh.n_cells if mesh else 0
        k = mesh.topology.n_corners if mesh else 0
        c_fixed = zeros(scalar, 0)
        nbr = opp = zeros(int, 0)
        if mesh:
            faces = mesh.topology.device_arrays(device)
            nbr, opp = faces.corner_nbr, faces.corner_opp
            c_fixed = fixed(mesh.temp, mesh.cell_body.numpy(), mesh.topology.centroids(mesh.x.numpy(), "origin"),
                            "wilkins")
            if mesh.peak_t.shape[0]:
                wp.copy(mesh.peak_t, mesh.temp)
        self.a = ConductionArrays(
            props=wp.array(props, dtype=self.KT.vec2, device=device),
            kten=wp.array(kten, dtype=self.KT.vec3, device=device),
            th_clock=wp.array(th.ravel(), dtype=wp.float64, device=device),
            flux=zeros(self.KT.vel, n_p), self_term=zeros(scalar, n_p), grad=zeros(self.KT.vel, n_p),
            t_prev=zeros(scalar, n_p), p_fixed=p_fixed,
            corner_nbr=nbr, corner_opp=opp,
            corner_g=zeros(scalar, k), corner_w=zeros(self.KT.vec2, k), cell_lsq=zeros(self.KT.mat22, n_c),
            cell_grad=zeros(self.KT.vec2, n_c), centre=zeros(wp.vec2d, n_c), heat=zeros(scalar, n_c), c_fixed=c_fixed,
            cell_active=zeros(int, n_c if mesh is not None and mesh.cell_level.shape[0] else 0),
            **{k: zeros(self.KT.vec2 if k.startswith("pair") else scalar, self.c.n if self.c else 0)
               for k in ("pair_g", "point_g", "pair_q", "point_q")},
            facet=zeros(self.KT.vel, n_p if self.c else 0))
        self.p, self.m = particles, mesh
        self._none = {"mat_id": zeros(int, 0), "x": zeros(wp.vec2d, 0),
                      **{k: zeros(scalar, 0) for k in ("vol_next", "half_spacing", "temp")}}

    @staticmethod
    def host_limit(scene) -> float:
        """A host estimate of the smallest explicit conduction step (s), from the bodies' spacings."""
        dt = math.inf
        for b in scene.bodies:
            th = scene.material(b.material).thermal
            if conductivity_scalar(th) <= 0 or not b.spacing:
                continue
            alpha = conductivity_scalar(th) / (scene.material(b.material).density * th.specific_heat)
            h = scene.numerics.smoothing_length
            c = kt.SPH_STABILITY * h * h if b.method == "sph" else 0.25
            dt = min(dt, c * b.spacing * b.spacing / alpha)
        return dt

    def _setup(self, th_clock, counters, every_face=False):
        """Per mechanical step, at x^n: cell centroids, contact conductances, face conductances, the limits.
        Kernel arguments are bound by name (stages/base.py) from the element sets, the contact links and the
        stage's arrays; th_clock is given (rate_matrix runs on its own), and the contact kernels take the
        particles' and cells' arrays under prefixed names (p_*, c_*, m_*: they read both). With local time
        steps the faces conduct at their levels (kernels/thermal.py cell_conductance; counters: the substep);
        every_face: all of them, once (rate_matrix)."""
        K, a, p, m, c, d = self.KT, self.a, self.p, self.m, self.c, self.device
        if m:
            launch(K.cell_centroids, m.n_cells, m, a, device=d)
        if c:
            launch(K.contact_conductance, c.n, c, a, device=d, p_mat=self._of(p, "mat_id"),
                   p_vol=self._of(p, "vol_next"), p_half=self._of(p, "half_spacing"), c_mat=self._of(m, "mat_id"),
                   m_x=self._of(m, "x"), p_x=self._of(p, "x"))
            launch(K.contact_gather, c.n, c, device=d, substep=-1, th_clock=th_clock, grid=c.grid.id,
                   sign=self.KT.scalar(1.0), val=a.pair_g, out=a.point_g)
        if p:
            launch(K.sph_limit, p.n, p, a, device=d, th_clock=th_clock)
        if m:
            launch(K.cell_conductance, m.n_cells, m, a, device=d, corner_pt=self._corner_pt, th_clock=th_clock,
                   counters=counters, **(self._every_face if every_face else {}))

    @property
    def _corner_pt(self):
        return self.c.corner_pt if self.c else self._none["mat_id"]

    def _of(self, sset, name):
        """sset.name, or an empty array of its kind when that element set is absent (kernel arguments)."""
        return getattr(sset, name) if sset is not None else self._none[name]

    @property
    def _every_face(self):
        """The arguments that make every face conduct, with weight 1 (no levels, no cell skipped)."""
        return {"cell_level": self._none["mat_id"], "cell_active": self._none["mat_id"]}

    def _substep(self, k, th_clock, p_fixed, c_fixed, p_peak, c_peak, every_face=False):
        """Substep k: contact exchange, then the particles' and the cells' conduction (all at the substep's
        start temperatures); every_face: as _setup's."""
        K, a, p, m, c, d = self.KT, self.a, self.p, self.m, self.c, self.device
        if c:
            launch(K.contact_rate, c.n, c, a, device=d, substep=k, th_clock=th_clock, p_temp=self._of(p, "temp"),
                   c_temp=self._of(m, "temp"))
            launch(K.contact_gather, c.n, c, device=d, substep=k, th_clock=th_clock, grid=c.grid.id,
                   sign=self.KT.scalar(-1.0), val=a.pair_q, out=a.point_q)
        if p:
            launch(K.sph_flux, p.n, p, a, device=d, substep=k, th_clock=th_clock)
            launch(K.sph_heat, p.n, p, a, device=d, substep=k, th_clock=th_clock, t_fixed=p_fixed, peak_t=p_peak)
        if m:
            act = {"cell_active": self._none["mat_id"]} if every_face else {}
            launch(K.cell_gradient, m.n_cells, m, a, device=d, substep=k, th_clock=th_clock, **act)
            launch(K.cell_flux, m.n_cells, m, a, device=d, substep=k, th_clock=th_clock, corner_pt=self._corner_pt,
                   **act)
            launch(K.cell_temperature, m.n_cells, m, a, device=d, substep=k, th_clock=th_clock, t_fixed=c_fixed,
                   peak_t=c_peak, **act)

    def launch(self, clock, counters):
        a, p, m = self.a, self.p, self.m
        self._setup(a.th_clock, counters)
        launch(self.KT.substeps, self.n_scenes, self, a, device=self.device, clock=clock)
        for k in range(self.n_max):
            self._substep(k, a.th_clock, a.p_fixed, a.c_fixed, p.peak_t if p else None, m.peak_t if m else None)

    def rate_matrix(self) -> np.ndarray:
        """Dense A with C dT/dt = A T at the current geometry (particles first, then cells; contact exchange
        included): a diagnostic for small bodies (tests, tools/bench_conduction.py): column sums 0 =
        conservation, rows 0 = constants kept, the symmetric part negative semi-definite = dissipation,
        eig(C^-1 A) = the explicit limit."""
        a, p, m, d = self.a, self.p, self.m, self.device
        th = wp.array(np.array([1e30, 1.0, 1.0, 0.0]), dtype=wp.float64, device=d)  # one substep of dt = 1
        sets = [s for s in (p, m) if s]
        none = wp.zeros(0, dtype=sets[0].temp.dtype, device=d)
        saved = [(s.temp.numpy().copy(), s.energy.numpy().copy(), s.wall_heat.numpy().copy()) for s in sets]
        self._setup(th, self._none["mat_id"], every_face=True)
        cap = np.concatenate([(s.mass if s is p else s.cell_mass).numpy() * a.props.numpy()[s.mat_id.numpy(), 1]
                              for s in sets])
        sizes = [len(t) for t, _, _ in saved]
        n = sum(sizes)
        out = np.zeros((n, n))
        for k in range(n):
            e = np.zeros(n, dtype=saved[0][0].dtype)
            e[k] = 1.0
            for s, part in zip(sets, np.split(e, np.cumsum(sizes)[:-1])):
                s.temp.assign(part)
            self._substep(0, th, none, none, none, none, every_face=True)
            out[:, k] = (np.concatenate([s.temp.numpy() for s in sets]) - e) * cap
        for s, (t, en, wh) in zip(sets, saved):
            s.temp.assign(t)
            s.energy.assign(en)
            if wh.size:
                s.wall_heat.assign(wh)
        return out


