"""Structure-of-arrays particle state on a Warp device.

All SPH bodies share one set of arrays; `body` and `mat_id` say which body
and material each particle belongs to. Arrays an effect does not need are
empty (size 0): temperature without thermal or temperature-dependent
strength, wall impulses without walls.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import warp as wp

from . import geometry
from .kernels import sph as ks
from .kernels.constitutive import MAX_COMPONENTS
from .materials import component_volumes, material_table
from .scene import initial_stress_state


def np_scalar(scalar):
    return np.float64 if scalar == wp.float64 else np.float32


@dataclass
class ParticleModel:
    """Built from the scene alone, constant over a run (a restart rebuilds it and checks the checkpoint's)."""

    body: wp.array  # int, body index
    mat_id: wp.array  # int, material index
    mass: wp.array  # kg (ring mass 2 pi r A rho0 in axisymmetry)
    h: wp.array  # smoothing length (m); support 2h
    half_spacing: wp.array  # m: a particle's half extent (walls, body extents)
    radius: wp.array  # float64 neighbour radius 2h (m)
    materials: wp.array  # Material structs
    table: wp.array  # (T, Y) rows for tabulated_temperature
    wall_point: wp.array  # vec2d
    wall_normal: wp.array  # vec2d, unit, into the domain
    wall_mu: wp.array  # float64 Coulomb coefficient per wall; empty when every wall is frictionless
    wall_temp: wp.array = None  # float64 temperature per wall (K); empty when no wall has one
    wall_h: wp.array = None  # float64 contact conductance per wall (W/(m^2 K)), 0: adiabatic; empty as wall_temp
    hold: wp.array = None  # int 1: the particle's velocity is held (a "fixed" boundary's velocity); empty: none
    hold_v: wp.array = None  # vec2 the held velocity (m/s); empty as held
    scene: wp.array = None  # int: the scene of each particle in a batch (warp_impact/batch.py); empty otherwise


@dataclass
class ParticleState:
    """What a step changes and the next step reads: with the model, exactly what a checkpoint holds."""

    x: wp.array  # vec2d positions at t^n (m)
    v: wp.array  # vec2 velocities at t^(n-1/2), or t^n when synchronised (m/s)
    vol: wp.array  # particle volume (m^3; m^2 per unit depth in plane strain)
    dev: wp.array  # vec3 deviatoric stress (Sxx, Syy, Sxy) (Pa)
    pres: wp.array  # EOS pressure (Pa)
    energy: wp.array  # specific internal energy (J/kg)
    eps_p: wp.array  # equivalent plastic strain
    w_plastic: wp.array  # specific plastic work (J/kg)
    temp: wp.array  # temperature (K), empty when not used
    peak_p: wp.array  # max EOS pressure seen (Pa)
    peak_t: wp.array  # max temperature seen (K), empty when not heated
    impulse: wp.array  # vec2 impulse received from walls (N s), empty without walls
    overflow: wp.array  # int[scenes] largest count seen above capacity (per scene of a batch)
    wall_heat: wp.array = None  # float64 heat received from walls with a temperature (J), empty without them
    hold_impulse: wp.array = None  # vec2d impulse the held velocity gave (N s), empty without held velocities
    hold_work: wp.array = None  # float64 work the held velocity did (J), empty without held velocities
    wall_loss: wp.array = None  # float64 kinetic energy the walls removed (J), empty unless [output] dissipation
    contact_loss: wp.array = None  # float64 kinetic energy the contact passes removed (J; a master's share may be
    #                                negative), empty unless [output] dissipation (kernels/ledger.py)
    mix_v: wp.array = None  # vec4 component specific volumes of a thermal_equilibrium mixture (m3/kg), 0 for
    #                         other materials' points; empty when no point's material is one


@dataclass
class ParticleScratch:
    """Per-step temporaries, written in a step before any reads them (not in a checkpoint)."""

    bmat: wp.array  # mat33 correction matrix B = T^-1
    self_grad: wp.array  # vec2 grad phi_i(x_i) = -sum_j grad phi_j(x_i) (forces' self term)
    vol_next: wp.array  # volume at level n, committed to vol by integrate
    sound: wp.array  # sound speed (m/s)
    av_switch: wp.array  # viscosity switch in [0, 1]: |div v| / (|div v| + |curl v|), floored
    acc: wp.array  # vec2 acceleration (m/s^2)
    edot: wp.array  # viscous heating rate at v^(n-1/2) (W/kg)
    av_acc: wp.array  # vec2 viscous part of acc (m/s^2)
    meff: wp.array  # effective mass (kg), eq. 1.30
    nbr: wp.array  # int (cap, N) neighbour-major lists
    count: wp.array  # int neighbour counts
    shepard: wp.array = None  # Shepard sum sum_j W_ij A_j (contact: surface particles), empty without contact
    art_r: wp.array = None  # vec3 (3D: vec6, as dev) artificial stress R (Pa): -eps x the tensile part of the stress; None unless
    #                         [numerics] artificial_stress (as art_acc, art_edot)
    art_acc: wp.array = None  # vec2 (3D: vec3) artificial-stress part of acc (m/s^2); None unless [numerics] artificial_stress
    art_edot: wp.array = None  # its work rate at v^(n-1/2) (W/kg); None unless [numerics] artificial_stress
    shift_dx: wp.array = None  # vec2 (3D: vec3) particle shift of the step (m), added to the drift; None unless
    #                            [numerics] particle_shift


class _ElementSet:
    """Elements seen through one object: ``p.x`` is ``p.state.x`` (Model, State and Scratch are dataclasses;
    an array name belongs to exactly one of them). Built from keyword arrays, each put in its part; the
    other keywords (counts, names, host maps) are plain attributes. The set keeps its parts' arrays as its
    own attributes too (a read is a plain attribute read: kernel arguments are bound by name at each
    launch), so an array is replaced through the set (``p.x = a`` sets ``p.state.x``), not through a part."""

    PARTS: dict = {}  # part name -> dataclass

    def __init__(self, **kw):
        for part, cls in self.PARTS.items():
            names = {f.name for f in dataclasses.fields(cls)}
            values = cls(**{k: kw.pop(k) for k in list(kw) if k in names})
            object.__setattr__(self, part, values)
            for f in dataclasses.fields(cls):
                object.__setattr__(self, f.name, getattr(values, f.name))
        for k, v in kw.items():
            object.__setattr__(self, k, v)

    def __setattr__(self, name, value):
        part = _OWNER.get((type(self), name))
        if part:
            setattr(getattr(self, part), name, value)
        object.__setattr__(self, name, value)


class Particles(_ElementSet):
    """All SPH particles: n, body_names, extras, and the arrays of .model, .state and .scratch by name.

    Units SI. Shapes (N,) unless noted. Positions are float64 always.
    """

    PARTS = {"model": ParticleModel, "state": ParticleState, "scratch": ParticleScratch}

    def __init__(self, n: int, body_names: list, extras: dict | None = None, **arrays):
        super().__init__(n=n, body_names=body_names, extras=extras or {}, **arrays)


def wall_heat_arrays(walls, device):
    """Temperatures and contact conductances of the rigid walls (float64, in the walls' order; both empty when
    no wall has a temperature: no wall-heat code runs, kernels/thermal.py wall_exchange)."""
    on = any(w.temperature is not None for w in walls)
    t = np.array([w.temperature or 0.0 for w in walls] if on else [], dtype=np.float64)
    h = np.array([w.conductance or 0.0 for w in walls] if on else [], dtype=np.float64)
    return wp.array(t, dtype=wp.float64, device=device), wp.array(h, dtype=wp.float64, device=device)


def held_velocities(scene, body_index, body: np.ndarray, pts: np.ndarray, method: str):
    """Per element (particles or nodes) 1 / 0: held by a "fixed" boundary's velocity, and that velocity (the last
    entry whose region holds it), or None when no such boundary holds elements of this method."""
    from .conduction import in_region
    from .scene import SceneError

    held, v, any_b = np.zeros(len(pts), dtype=np.int32), np.zeros((len(pts), pts.shape[1])), False
    for i, b in enumerate(scene.boundaries):
        if b.type != "fixed" or b.velocity is None or scene.body(b.body).method != method:
            continue
        inside = (body == body_index[b.body]) & in_region(b.region, pts)
        if not inside.any():
            label = f'[[boundary]] "{b.name}"' if b.name else f"[[boundary]] #{i}"
            raise SceneError(f'{scene.source}: {label}: key "region": expected a region holding at least one '
                             f"{'particle' if method == 'sph' else 'node'} of body {b.body!r}, got none")
        held[inside], v[inside], any_b = 1, b.velocity, True
    return (held, v) if any_b else None


def wall_arrays(walls, device, dim: int = 2):
    """Points and unit normals (into the domain) of the rigid walls, as vec2d (dim 3: vec3d) arrays (maybe empty), and their
    friction coefficients (float64, in the same order; empty when every wall is frictionless: no friction
    code runs, kernels/clock.py rigid_walls)."""
    p = np.array([w.point for w in walls], dtype=np.float64).reshape(-1, dim)
    n = np.array([w.normal for w in walls], dtype=np.float64).reshape(-1, dim)
    mu = np.array([w.friction for w in walls], dtype=np.float64)
    vec = wp.vec3d if dim == 3 else wp.vec2d
    return (wp.array(p, dtype=vec, device=device), wp.array(n, dtype=vec, device=device),
            wp.array(mu if np.any(mu > 0) else mu[:0], dtype=wp.float64, device=device))


def body_start_state(b, mat) -> tuple[float, tuple, float]:
    """(density, deviator, pressure) a body starts at: the material's density and zero stress, or the state of
    its [[body]] stress (scene.initial_stress_state); a body without one is untouched (bit for bit)."""
    if any(b.stress):
        return initial_stress_state(b.stress, mat)
    return mat.density, (0.0, 0.0, 0.0), 0.0


def symmetry_planes(scene) -> list:
    """(point, unit normal) of the scene's symmetry planes (3D: they cut the bodies, geometry.particles_for_solid)."""
    return [(b.point, b.normal) for b in scene.boundaries if b.type == "symmetry"]


def build_particles(scene, K, scalar, device, use_temperature, heating, walls, strength_on, body_index,
                    contact=False, body_scene=None, art_stress=False, shift=False, dissipation=False):
    """All SPH particles of the scene's bodies. body_scene: in a batch, the scene of each body (by index);
    art_stress: the artificial stress' work arrays (None without it); shift: the particle shift's array (None
    without it); dissipation: the walls' and the contact passes' kinetic-energy ledgers (empty without it)."""
    axisym = scene.scene.geometry == "axisymmetric"
    dim = K.dim  # 3: geometry = "3d" (kernels/sph.py build_sph(dim=3): vec3d positions, 6-component deviators, 4 x 4 B)
    h_factor = scene.numerics.smoothing_length
    mats, table, mat_ids = material_table(scene, K.Material, K.vec2, device, strength_on)
    xs, vols, areas, hs, bids, mids, vels, temps, rho0 = [], [], [], [], [], [], [], [], []
    names, devs, ps0, mat_counts = [], [], [], []
    for b in scene.bodies:
        if b.method != "sph":
            continue
        ps = (geometry.particles_for_solid(b.shape, b.spacing, symmetry_planes(scene)) if dim == 3 else
              geometry.particles_for_shape(b.shape, b.spacing, axisym))
        if len(ps.x) == 0:
            raise ValueError(f"body {b.name!r}: the shape holds no particle at spacing {b.spacing}")
        k = body_index[b.name]
        names.append(b.name)
        m = scene.material(b.material)
        n = len(ps.x)
        xs.append(ps.x)
        areas.append(ps.area)
        vols.append(ps.area.copy() if dim == 3 else geometry.volumes(ps, axisym))
        spacing = b.spacing or float(np.sqrt(ps.area.mean()))  # mesh shapes may omit it: the mean cell size
        hs.append(np.full(n, h_factor * spacing))
        bids.append(np.full(n, k))
        mids.append(np.full(n, mat_ids[m.name]))
        vels.append(np.tile(np.asarray(b.velocity, dtype=np.float64), (n, 1)))
        temps.append(np.full(n, b.temperature))
        rho_b, dev_b, p_b = body_start_state(b, m)
        rho0.append(np.full(n, rho_b))
        devs.append(np.tile(np.asarray(dev_b if dim == 2 else (0.0,) * 6, dtype=np.float64), (n, 1)))  # 3D: no
        # initial stress (scene.py refuses it)
        ps0.append(np.full(n, p_b))
        mat_counts.append((m, n))
    x = np.concatenate(xs)
    n = len(x)
    f = np_scalar(scalar)
    vol = np.concatenate(vols)
    h = np.concatenate(hs)
    mass = np.concatenate(rho0) * vol
    half = 0.5 * (np.sqrt(np.concatenate(areas)) if dim == 2 else np.cbrt(np.concatenate(areas)))
    counts_guess = int(np.pi * 4.0 * h_factor**2) + 1 if dim == 2 else int(4.0 / 3.0 * np.pi * 8.0 * h_factor**3) + 1
    cap = max(64, 8 * counts_guess) if dim == 2 else 4 * counts_guess  # room for 8x areal compaction (the rim
    # of a mushroomed bar); 3D: 4x volumetric (memory: cap ints per particle)

    def arr(a, dtype):
        return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)

    def zeros(dtype, m=n):
        return wp.zeros(m, dtype=dtype, device=device)

    temp = arr(np.concatenate(temps).astype(f), scalar) if use_temperature else zeros(scalar, 0)
    wall_p, wall_n, wall_mu = wall_arrays(walls, device, dim)
    wall_t, wall_h = wall_heat_arrays(walls, device)
    bid = np.concatenate(bids).astype(np.int32)
    vel = np.concatenate(vels)
    hv = held_velocities(scene, body_index, bid, x, "sph")
    if hv is not None:  # held particles start at their velocity
        vel[hv[0] == 1] = hv[1][hv[0] == 1]
    return Particles(
        wall_temp=wall_t, wall_h=wall_h, wall_heat=zeros(wp.float64, n if wall_t.shape[0] else 0),
        hold=arr(hv[0], int) if hv is not None else zeros(int, 0),
        hold_v=arr(hv[1].astype(f), K.vel) if hv is not None else zeros(K.vel, 0),
        hold_impulse=zeros(K.pos, n if hv is not None else 0),
        hold_work=zeros(wp.float64, n if hv is not None else 0),
        wall_loss=zeros(wp.float64, n if dissipation and len(walls) else 0),
        contact_loss=zeros(wp.float64, n if dissipation and contact else 0),
        mix_v=arr(component_volumes(scene, mat_counts).astype(f), wp.types.vector(MAX_COMPONENTS, scalar)),
        n=n,
        body_names=names,
        body=arr(bid, int),
        mat_id=arr(np.concatenate(mids).astype(np.int32), int),
        mass=arr(mass.astype(f), scalar),
        h=arr(h.astype(f), scalar),
        half_spacing=arr(half.astype(f), scalar),
        radius=arr(2.0 * h, wp.float64),
        materials=mats,
        table=table,
        wall_point=wall_p,
        wall_normal=wall_n,
        wall_mu=wall_mu,
        x=arr(x, K.pos),
        v=arr(vel.astype(f), K.vel),
        vol=arr(vol.astype(f), scalar),
        dev=arr(np.concatenate(devs).astype(f), K.dev_t),
        pres=arr(np.concatenate(ps0).astype(f), scalar),
        energy=zeros(scalar),
        eps_p=zeros(scalar),
        w_plastic=zeros(scalar),
        temp=temp,
        peak_p=zeros(scalar),
        peak_t=wp.clone(temp) if heating else zeros(scalar, 0),
        impulse=zeros(K.vel) if len(walls) else zeros(K.vel, 0),
        bmat=zeros(K.bmat_t),
        self_grad=zeros(K.vel),
        vol_next=arr(vol.astype(f), scalar),
        sound=zeros(scalar),
        av_switch=zeros(scalar),
        acc=zeros(K.vel),
        edot=zeros(scalar),
        av_acc=zeros(K.vel),
        meff=zeros(scalar),
        nbr=wp.zeros((cap, n), dtype=int, device=device),
        count=zeros(int),
        overflow=zeros(int, 1 if body_scene is None else int(max(body_scene)) + 1),
        shepard=zeros(scalar) if contact else zeros(scalar, 0),
        scene=zeros(int, 0) if body_scene is None else
        arr(np.asarray(body_scene, dtype=np.int32)[np.concatenate(bids)], int),
        art_r=zeros(K.dev_t) if art_stress else None,
        art_acc=zeros(K.vel) if art_stress else None,
        art_edot=zeros(scalar) if art_stress else None,
        shift_dx=zeros(K.vel) if shift else None,
    )


def new_clock(device, t0: float, dt_min, cfl):
    """Clock and counters of one scene, or of a batch when dt_min and cfl are sequences (one per scene,
    stored scene after scene: kernels/clock.py)."""
    dt_min, cfl = np.atleast_1d(dt_min), np.atleast_1d(cfl)
    c = np.zeros((len(dt_min), ks.N_CLOCK))
    c[:, ks.T_NOW] = t0
    c[:, ks.DT_CAND] = 1e30
    c[:, ks.T_STOP] = t0
    c[:, ks.DT_MIN] = dt_min
    c[:, ks.CFL] = cfl
    counters = np.zeros((len(dt_min), ks.N_COUNTERS), dtype=np.int32)
    counters[:, [ks.FAULT_PARTICLE, ks.FAULT_CELL, ks.FAULT_NODE]] = np.iinfo(np.int32).max
    return (wp.array(c.ravel(), dtype=wp.float64, device=device),
            wp.array(counters.ravel(), dtype=int, device=device))


@dataclass
class MeshModel:
    """Built from the scene alone, constant over a run. A corner is an entry of cell_nodes (cell c owns corners
    cell_start[c] .. cell_start[c+1]-1)."""

    cell_start: wp.array  # int (C+1,)
    cell_nodes: wp.array  # int (K,), counter-clockwise per cell
    cell_mass: wp.array  # kg (ring mass in axisymmetry)
    cell_body: wp.array  # int, body index
    mat_id: wp.array  # int, material index per cell
    node_mass: wp.array  # kg: sum of the corner masses rho0 A_P^k (or volumes of revolution)
    node_body: wp.array  # int
    node_start: wp.array  # int (M+1,): node -> corners CSR
    node_corners: wp.array  # int (K,)
    on_axis: wp.array  # int: 1 for nodes on the axis of an axisymmetric body (kept there), else 0
    materials: wp.array
    table: wp.array
    wall_point: wp.array
    wall_normal: wp.array
    wall_mu: wp.array  # float64 Coulomb coefficient per wall; empty when every wall is frictionless
    x_ref: wp.array  # vec2d initial node positions (the hourglass stiffness' reference)
    wall_temp: wp.array = None  # float64 temperature per wall (K); empty when no wall has one
    wall_h: wp.array = None  # float64 contact conductance per wall (W/(m^2 K)), 0: adiabatic; empty as wall_temp
    hold: wp.array = None  # int per node 1: its velocity is held (a "fixed" boundary's velocity); empty: none
    hold_v: wp.array = None  # vec2 per node: the held velocity (m/s); empty as held
    cell_scene: wp.array = None  # int: the scene of each cell in a batch (warp_impact/batch.py); empty otherwise
    node_scene: wp.array = None  # int: the scene of each node in a batch; empty otherwise


@dataclass
class MeshState:
    """What a step changes and the next step reads: with the model, exactly what a checkpoint holds. Cells keep
    their forces, viscosity and hourglass terms between their updates (local steps)."""

    x: wp.array  # vec2d node positions (m)
    v: wp.array  # vec2 node velocities (m/s)
    impulse: wp.array  # vec2 wall impulse per node (N s), empty without walls
    vol: wp.array  # cell volume (m^3, m^2 per unit depth in plane strain)
    dev: wp.array  # vec3 deviator (Pa)
    pres: wp.array  # EOS pressure (Pa)
    visc: wp.array  # artificial viscous pressure q (Pa)
    energy: wp.array  # specific internal energy (J/kg)
    eps_p: wp.array
    w_plastic: wp.array  # J/kg
    temp: wp.array  # K, empty when unused
    peak_p: wp.array
    peak_t: wp.array
    corner_force: wp.array  # vec2 (K,)
    hg_power: wp.array  # W: anti-hourglass power per cell
    corner_hg: wp.array  # vec2 anti-hourglass viscous + sub-zonal force per corner (their work: cell_heat)
    hg_energy: wp.array  # J: the hourglass stiffness's stored energy per cell (part of internal energy)
    # Local time stepping (empty with the global step):
    cell_level: wp.array  # int: the cell updates every 2^level base steps
    cell_t_last: wp.array  # float64: time of the cell's last update (s)
    corner_x_prev: wp.array  # vec2d: node positions at the cell's last update, per corner
    cell_dt: wp.array  # the cell's own stable step (s)
    cell_elapsed: wp.array  # the period of its last update (s)
    corner_impulse: wp.array  # vec2 (K,): a cell's impulse for its nodes, consumed by node_update
    corner_friction: wp.array = None  # (K,) J: wall friction work of a corner's node since its cell's last
    #                                   cell_heat, which takes it; empty without wall friction
    wall_heat: wp.array = None  # float64 per cell: heat received from walls with a temperature (J); empty without
    hold_impulse: wp.array = None  # vec2d per node: impulse the held velocity gave (N s); empty without
    hold_work: wp.array = None  # float64 per node: work the held velocity did (J); empty without
    mix_v: wp.array = None  # vec4 per cell: component specific volumes of a thermal_equilibrium mixture (m3/kg),
    #                         0 for other materials' cells; empty when no cell's material is one


@dataclass
class MeshScratch:
    """Per-step temporaries: none (every mesh array is read by a later step)."""


class MeshCells(_ElementSet):
    """All Wilkins (mesh) bodies: nodes, polygon cells (CSR), corners; n_nodes, n_cells and the host maps
    (connectivity, boundary_edges, topology), and the arrays of .model, .state and .scratch by name."""

    PARTS = {"model": MeshModel, "state": MeshState, "scratch": MeshScratch}

    def __init__(self, n_nodes: int, n_cells: int, connectivity: tuple = (), boundary_edges=None, topology=None,
                 **arrays):
        # connectivity: host int32 copies (cell_start, cell_nodes) for output; boundary_edges: host (E, 2) int32
        # free-boundary edges a -> b, counter-clockwise, all bodies; topology: MeshTopology of all bodies
        # (warp_impact/topology.py), of which cell_start, cell_nodes, node_start, node_corners are device copies
        super().__init__(n_nodes=n_nodes, n_cells=n_cells, connectivity=connectivity, boundary_edges=boundary_edges,
                         topology=topology, **arrays)


def build_mesh(scene, KW, scalar, device, use_temperature, heating, walls, strength_on, body_index, local=False,
               body_scene=None):
    """All Wilkins cells and nodes of the scene's bodies, body after body (so in a batch scene after scene: each
    scene's nodes and cells are contiguous). body_scene: in a batch, the scene of each body (by index)."""
    from .mesh import PolyMesh, corner_layout, mesh_for_shape
    from .topology import MeshTopology

    axisym = scene.scene.geometry == "axisymmetric"
    mats, table, mat_ids = material_table(scene, KW.Material, KW.vec2, device, strength_on)
    pts, starts, nodes, crho, cbody, cmat, nbody, vel, ctemp = [], [0], [], [], [], [], [], [], []
    keys = []
    cdev, cpres, mat_counts = [], [], []
    n_off = k_off = 0
    for b in scene.bodies:
        if b.method != "wilkins":
            continue
        key = _geometry_key(("mesh", b.shape, b.spacing, b.mesh, axisym)) if b.shape.type != "mesh" else None
        keys.append(key)
        mesh = _cached(key, lambda: mesh_for_shape(b.shape, b.spacing, b.mesh, axisym, f"body {b.name!r}"))  # checked
        pts.append(mesh.points)
        starts.extend((mesh.cell_start[1:] + k_off).tolist())
        nodes.append(mesh.cell_nodes + n_off)
        rho_b, dev_b, p_b = body_start_state(b, scene.material(b.material))
        crho.append(np.full(mesh.n_cells, rho_b))
        mat_counts.append((scene.material(b.material), mesh.n_cells))
        cdev.append(np.tile(np.asarray(dev_b, dtype=np.float64), (mesh.n_cells, 1)))
        cpres.append(np.full(mesh.n_cells, p_b))
        cbody.append(np.full(mesh.n_cells, body_index[b.name]))
        cmat.append(np.full(mesh.n_cells, mat_ids[b.material]))
        nbody.append(np.full(mesh.n_nodes, body_index[b.name]))
        vel.append(np.tile(np.asarray(b.velocity, dtype=np.float64), (mesh.n_nodes, 1)))
        ctemp.append(np.full(mesh.n_cells, b.temperature))
        n_off += mesh.n_nodes
        k_off += len(mesh.cell_nodes)
    f = np_scalar(scalar)
    x = np.concatenate(pts)
    n_nodes, n_cells = len(x), len(starts) - 1
    cell_start = np.asarray(starts, dtype=np.int32)
    cell_nodes = np.concatenate(nodes).astype(np.int32)
    # one topology and one corner layout of all bodies (every sum of the layout runs within a cell or over
    # a node's corners, which belong to one body: the same numbers as body by body)
    def layout():
        topo = MeshTopology(cell_start, cell_nodes, n_nodes)
        return topo, corner_layout(PolyMesh(x, cell_start, cell_nodes), axisym, topo)

    topo, lay = _cached(("layout", tuple(keys)) if None not in keys else None, layout)
    rho_cells = np.concatenate(crho)
    cvol = lay.corner_volume if axisym else lay.corner_area
    nmass = np.zeros(n_nodes)
    np.add.at(nmass, lay.corner_node, rho_cells[topo.owner] * cvol)
    cell_vol = np.zeros(n_cells)
    np.add.at(cell_vol, lay.corner_cell, cvol)
    cmass = rho_cells * cell_vol
    dev = topo.device_arrays(device)

    def arr(a, dtype):
        return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)

    def zeros(dtype, m):
        return wp.zeros(m, dtype=dtype, device=device)

    vol0 = cmass / rho_cells
    temp = arr(np.concatenate(ctemp).astype(f), scalar) if use_temperature else zeros(scalar, 0)
    wall_p, wall_n, wall_mu = wall_arrays(walls, device)
    wall_t, wall_h = wall_heat_arrays(walls, device)
    nbid = np.concatenate(nbody)
    vel = np.concatenate(vel)
    hv = held_velocities(scene, body_index, nbid, x, "wilkins")
    if hv is not None:  # held nodes start at their velocity
        vel[hv[0] == 1] = hv[1][hv[0] == 1]
    return MeshCells(
        wall_temp=wall_t, wall_h=wall_h, wall_heat=zeros(wp.float64, n_cells if wall_t.shape[0] else 0),
        hold=arr(hv[0], int) if hv is not None else zeros(int, 0),
        hold_v=arr(hv[1].astype(f), KW.vec2) if hv is not None else zeros(KW.vec2, 0),
        hold_impulse=zeros(wp.vec2d, n_nodes if hv is not None else 0),
        hold_work=zeros(wp.float64, n_nodes if hv is not None else 0),
        n_nodes=n_nodes, n_cells=n_cells,
        cell_start=dev.cell_start, cell_nodes=dev.cell_nodes,
        cell_mass=arr(cmass.astype(f), scalar),
        cell_body=arr(np.concatenate(cbody).astype(np.int32), int),
        mat_id=arr(np.concatenate(cmat).astype(np.int32), int),
        node_mass=arr(nmass.astype(f), scalar),
        node_body=arr(np.concatenate(nbody).astype(np.int32), int),
        node_start=dev.node_start, node_corners=dev.node_corners,
        on_axis=arr((axisym & (x[:, 1] == 0.0)).astype(np.int32), int),
        materials=mats, table=table,
        wall_point=wall_p, wall_normal=wall_n, wall_mu=wall_mu,
        x=arr(x, wp.vec2d), x_ref=arr(x, wp.vec2d), v=arr(vel.astype(f), KW.vec2),
        impulse=zeros(KW.vec2, n_nodes if len(walls) else 0),
        vol=arr(vol0.astype(f), scalar), dev=arr(np.concatenate(cdev).astype(f), KW.vec3),
        pres=arr(np.concatenate(cpres).astype(f), scalar),
        visc=zeros(scalar, n_cells), energy=zeros(scalar, n_cells), eps_p=zeros(scalar, n_cells),
        w_plastic=zeros(scalar, n_cells), temp=temp, peak_p=zeros(scalar, n_cells),
        peak_t=wp.clone(temp) if heating else zeros(scalar, 0),
        corner_force=zeros(KW.vec2, len(cell_nodes)), hg_power=zeros(scalar, n_cells),
        corner_hg=zeros(KW.vec2, len(cell_nodes)), hg_energy=zeros(scalar, n_cells),
        cell_level=zeros(int, n_cells if local else 0), cell_t_last=zeros(wp.float64, n_cells if local else 0),
        corner_x_prev=arr(x[cell_nodes], wp.vec2d) if local else zeros(wp.vec2d, 0),
        cell_dt=zeros(scalar, n_cells if local else 0), cell_elapsed=zeros(scalar, n_cells if local else 0),
        corner_impulse=zeros(KW.vec2, len(cell_nodes) if local else 0),
        corner_friction=zeros(scalar, len(cell_nodes) if wall_mu.shape[0] else 0),
        mix_v=arr(component_volumes(scene, mat_counts).astype(f), wp.types.vector(MAX_COMPONENTS, scalar)),
        connectivity=(cell_start, cell_nodes),
        boundary_edges=topo.boundary_edges,
        topology=topo,
        cell_scene=zeros(int, 0) if body_scene is None else
        arr(np.asarray(body_scene, dtype=np.int32)[np.concatenate(cbody)], int),
        node_scene=zeros(int, 0) if body_scene is None else
        arr(np.asarray(body_scene, dtype=np.int32)[np.concatenate(nbody)], int),
    )


# Meshes of the last few geometries (host, read only): a sweep's cases of one geometry, built one after the other
# (a slot that takes a new case builds it: batch.Batch.refill), mesh them once.
_GEOMETRY: dict = {}
_GEOMETRY_MAX = 4


def _geometry_key(key):
    try:
        hash(key)
        return key
    except TypeError:
        return None


def _cached(key, make):
    if key is None:
        return make()
    if key not in _GEOMETRY:
        if len(_GEOMETRY) >= _GEOMETRY_MAX:
            _GEOMETRY.pop(next(iter(_GEOMETRY)))
        _GEOMETRY[key] = make()
    return _GEOMETRY[key]


# Which part holds each array name (an array name belongs to one part: tests/test_stages.py)
_OWNER = {(kind, f.name): part for kind in (Particles, MeshCells) for part, cls in kind.PARTS.items()
          for f in dataclasses.fields(cls)}
# Built from the scene but not in a checkpoint: the material structs and a batch's scene indices
_REBUILT = ("materials", "scene", "cell_scene", "node_scene")


def _names(kind, part) -> tuple:
    return tuple(f.name for f in dataclasses.fields(kind.PARTS[part]) if f.name not in _REBUILT)


# MODEL   built from the scene alone (a restart rebuilds them and checks they match the checkpoint's);
# STATE   what a step changes and the next step reads: exactly what a checkpoint holds besides the model;
# SCRATCH per-step temporaries, written in a step before they are read (not in a checkpoint; a restart
#         from a checkpoint without them is bit for bit: tests/test_restart.py).
MODEL_ARRAYS = {kind: _names(kind, "model") for kind in (Particles, MeshCells)}
STATE_ARRAYS = {kind: _names(kind, "state") for kind in (Particles, MeshCells)}
SCRATCH_ARRAYS = {kind: _names(kind, "scratch") for kind in (Particles, MeshCells)}


def state_arrays(obj) -> dict:
    """name -> wp.array of the model and state arrays of a Particles or MeshCells (not the scratch ones, nor
    the material structs: they come from the scene)."""
    kind = type(obj)
    return {name: getattr(obj, name) for name in MODEL_ARRAYS[kind] + STATE_ARRAYS[kind]
            if isinstance(getattr(obj, name), wp.array)}
