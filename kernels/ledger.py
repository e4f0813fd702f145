"""The dissipation ledger ([output] dissipation; docs/methods.md: dissipation): the kinetic energy that the
kinematic contact passes remove, per particle (the rigid walls' share is measured in kernels/sph.py: integrate).

Where the energy is measured. A correction changes v^(n+1/2) by dv after the kick (the walls) or after the drift
(the contact passes); v^(n+1/2) = v^n + a^n dt^(n+1/2) / 2, with a^n fixed, so the correction changes the
synchronous velocity v^n of the step by the same dv, and the energy that summary.json's balances read (at the
synchronous velocities of the stops) by 1/2 m (|u + dv|^2 - |u|^2), u = v^(n+1/2) - a^n dt^(n+1/2) / 2 = v^n.
Measured at v^(n+1/2) instead (1/2 m (|v + dv|^2 - |v|^2)) the ledger exceeded the energy lost by 54 % of it
on a 6-particle stream on a wall at cfl 0.3 (the correction dv opposes a^n, which keeps pressing the contact
layer on: the difference m dv . a^n dt / 2 is O(dt) per event and of one sign); at v^n it falls short of it by
4.7 % (docs/coating.md).
Only SPH particles (scene.py refuses the key with mesh bodies); float64 accumulators, one per particle (no
atomics), summed per body on the host in index order."""

import functools

import warp as wp

from . import module_decorators
from .clock import DT_NEXT, N_CLOCK, scene_of


@functools.cache
def build_ledger(scalar):
    tag = "f64" if scalar == wp.float64 else "f32"
    func, kernel = module_decorators(f"warp_impact_ledger_{tag}")
    vec2 = wp.types.vector(2, scalar)

    @kernel
    def contact_ledger(mass: wp.array(dtype=scalar), acc: wp.array(dtype=vec2), gravity: vec2,
                       hold: wp.array(dtype=int), scene: wp.array(dtype=int), clock: wp.array(dtype=wp.float64),
                       v_pre: wp.array(dtype=vec2), v: wp.array(dtype=vec2), contact_loss: wp.array(dtype=wp.float64)):
        """contact_loss += the kinetic energy the contact passes took from the particle (v_pre: its velocity
        before them, v: after), at the synchronous velocity of the step (module docstring)."""
        i = wp.tid()
        a = acc[i] + gravity
        if hold.shape[0] > 0:
            if hold[i] != 0:  # a held particle's v^(n+1/2) is its held velocity: no kick to undo
                a = vec2()
        h = wp.float64(0.5) * clock[scene_of(scene, i) * N_CLOCK + DT_NEXT]
        ah = wp.vec2d(wp.float64(a[0]), wp.float64(a[1])) * h
        u1 = wp.vec2d(wp.float64(v_pre[i][0]), wp.float64(v_pre[i][1])) - ah
        u2 = wp.vec2d(wp.float64(v[i][0]), wp.float64(v[i][1])) - ah
        contact_loss[i] = contact_loss[i] + wp.float64(0.5) * wp.float64(mass[i]) * (wp.dot(u1, u1) - wp.dot(u2, u2))

    return contact_ledger
