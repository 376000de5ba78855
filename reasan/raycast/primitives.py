"""Ray intersections with the obstacle primitives (warp functions shared by the fan and the LiDAR).

Obstacles stand on the ground: a vertical cylinder (centre, radius, height) or a box yawed about z
(centre, half extents, yaw, height), both spanning z in [0, height]. Each function returns the ray
parameter of the first surface along the ray (the exit from inside, as MuJoCo's mj_ray), or -1 on a miss.
"""

from __future__ import annotations

from reasan.devices import import_warp

wp = import_warp()

if wp is not None:

    @wp.func
    def slab(o: float, d: float, lo: float, hi: float, t_near: float, t_far: float) -> wp.vec2:
        # returns updated (t_near, t_far); an empty interval is signalled by t_near > t_far
        if wp.abs(d) < 1.0e-12:
            if o < lo or o > hi:
                return wp.vec2(1.0, -1.0)
            return wp.vec2(t_near, t_far)
        t1 = (lo - o) / d
        t2 = (hi - o) / d
        return wp.vec2(wp.max(t_near, wp.min(t1, t2)), wp.min(t_far, wp.max(t1, t2)))

    @wp.func
    def first_t(t_near: float, t_far: float) -> float:
        if t_near > t_far or t_far < 0.0:
            return -1.0
        if t_near >= 0.0:
            return t_near
        return t_far

    @wp.func
    def reported_distance(start: wp.vec3, dx: float, dy: float, t: float, reference: wp.vec3,
                          use_reference: int) -> float:
        # a horizontal ray's hit at parameter t: t itself, or its distance from the reference point (base origin)
        if use_reference == 0:
            return t
        hx = start[0] + t * dx - reference[0]
        hy = start[1] + t * dy - reference[1]
        hz = start[2] - reference[2]
        return wp.sqrt(hx * hx + hy * hy + hz * hz)

    @wp.func
    def ray_box(o: wp.vec3, d: wp.vec3, cx: float, cy: float, hx: float, hy: float, yaw: float, h: float) -> float:
        c = wp.cos(yaw)
        s = wp.sin(yaw)
        px = c * (o[0] - cx) + s * (o[1] - cy)
        py = -s * (o[0] - cx) + c * (o[1] - cy)
        ux = c * d[0] + s * d[1]
        uy = -s * d[0] + c * d[1]
        iv = wp.vec2(-1.0e30, 1.0e30)
        iv = slab(px, ux, -hx, hx, iv[0], iv[1])
        iv = slab(py, uy, -hy, hy, iv[0], iv[1])
        iv = slab(o[2], d[2], 0.0, h, iv[0], iv[1])
        return first_t(iv[0], iv[1])

    @wp.func
    def ray_cylinder(o: wp.vec3, d: wp.vec3, cx: float, cy: float, r: float, h: float) -> float:
        fx = o[0] - cx
        fy = o[1] - cy
        a = d[0] * d[0] + d[1] * d[1]
        t_near = float(-1.0e30)
        t_far = float(1.0e30)
        if a < 1.0e-12:  # vertical ray: inside the disc or never
            if fx * fx + fy * fy > r * r:
                return -1.0
        else:
            b = fx * d[0] + fy * d[1]
            perp = fx * d[1] - fy * d[0]
            disc = a * r * r - perp * perp  # = b^2 - a (|f|^2 - r^2), without cancelling two large squares
            if disc < 0.0:
                return -1.0
            sq = wp.sqrt(disc)
            t_near = (-b - sq) / a
            t_far = (-b + sq) / a
        iv = slab(o[2], d[2], 0.0, h, t_near, t_far)
        return first_t(iv[0], iv[1])

