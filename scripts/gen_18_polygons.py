#!/usr/bin/env python3
"""Generate cases/sedimentation_18_polygons.toml: 18 convex and concave polygons settling.

The paper's multiple-particle test (§3.3) drops 18 convex and concave polygons with 4 to 10
vertices, of sizes like the DKT particles, in a 2 cm x 8 cm box of water. It gives no
coordinates, so this script draws a set reproducibly from a seed and writes the whole case
file (fluid, DEM and the [[particles]] list):

    python3 scripts/gen_18_polygons.py --seed 18

What it guarantees, checked after rounding the coordinates that go into the file:

* every polygon is simple and counter-clockwise, has 4-10 vertices, a span (largest
  vertex-to-vertex distance) of 0.15-0.30 cm, convex corners of at least MIN_ANGLE_DEG and
  edges of at least MIN_EDGE (two lattice spacings);
* half of them are convex, half concave (at least one reflex vertex);
* vertices are given about the polygon's area centroid, already rotated (angle = 0 in the
  file), so `position` is the centroid and nothing depends on the solver's angle convention;
* every polygon lies in the upper part of the box, at least WALL_GAP from the side walls,
  and at least GAP (a few lattice spacings) from every other polygon (exact polygon
  distance).

Pure Python standard library; the same seed gives the same file on any platform (only
`random.Random` with a fixed seed and basic float arithmetic are used, and coordinates are
printed rounded to 0.1 micrometre).
"""

import argparse
import math
import os
import random
import sys

# ---- the box and the lattice (must match the [domain] written below) ----
LX = 0.02          # m
LY = 0.08          # m
H = 1.0e-4         # m, lattice spacing

# ---- placement ----
N_PARTICLES = 18
WALL_GAP = 1.0e-3            # m (10 h) from the left and right walls
GAP = 4.0 * H                # m, smallest distance between two polygons
Y_MIN = 0.045                # m, the lowest centroid allowed (upper part of the box)
Y_MAX = 0.0755               # m, the highest (top wall at 0.08 m; keeps >= 3 mm below it)

# ---- shapes ----
SPAN_MIN = 1.5e-3            # m, smallest largest-extent
SPAN_MAX = 3.0e-3            # m
MIN_ANGLE_DEG = 50.0         # smallest convex interior angle (no needle tips)
MIN_EDGE = 2.0 * H           # m
ROUND = 1e-7                 # m, coordinates are written rounded to this

DENSITY = 2750.0             # kg/m^3, the paper's 2.75 g/cm^3


# ------------------------------------------------------------------------------------------
# small plane geometry
# ------------------------------------------------------------------------------------------

def cross(o, a, b):
    """z of (a - o) x (b - o)."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def signed_area(v):
    s = 0.0
    n = len(v)
    for i in range(n):
        x0, y0 = v[i]
        x1, y1 = v[(i + 1) % n]
        s += x0 * y1 - x1 * y0
    return 0.5 * s


def centroid(v):
    a = signed_area(v)
    cx = cy = 0.0
    n = len(v)
    for i in range(n):
        x0, y0 = v[i]
        x1, y1 = v[(i + 1) % n]
        w = x0 * y1 - x1 * y0
        cx += (x0 + x1) * w
        cy += (y0 + y1) * w
    return cx / (6.0 * a), cy / (6.0 * a)


def interior_angles(v):
    """Interior angle at every vertex of a CCW polygon, radians in (0, 2 pi)."""
    n = len(v)
    out = []
    for i in range(n):
        p, c, q = v[i - 1], v[i], v[(i + 1) % n]
        a1 = math.atan2(p[1] - c[1], p[0] - c[0])
        a2 = math.atan2(q[1] - c[1], q[0] - c[0])
        # CCW polygon: the interior lies to the left of each edge; the interior angle at c is
        # the turn from the direction c->q counter-clockwise round to c->p.
        ang = (a1 - a2) % (2.0 * math.pi)
        out.append(ang)
    return out


def segments_cross(p1, p2, q1, q2):
    """Closed segments p1p2 and q1q2 intersect (touching counts)."""
    d1 = cross(q1, q2, p1)
    d2 = cross(q1, q2, p2)
    d3 = cross(p1, p2, q1)
    d4 = cross(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 != 0 and d2 != 0 \
            and d3 != 0 and d4 != 0:
        return True

    def on(a, b, c):  # c on segment ab, given collinear
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and \
            min(a[1], b[1]) <= c[1] <= max(a[1], b[1])
    return (d1 == 0 and on(q1, q2, p1)) or (d2 == 0 and on(q1, q2, p2)) or \
        (d3 == 0 and on(p1, p2, q1)) or (d4 == 0 and on(p1, p2, q2))


def is_simple(v):
    n = len(v)
    for i in range(n):
        a1, a2 = v[i], v[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i or (j + 1) % n == i or j == (i + 1) % n:
                continue  # adjacent edges share a vertex
            if segments_cross(a1, a2, v[j], v[(j + 1) % n]):
                return False
    return True


def point_in_polygon(p, v):
    inside = False
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if x > p[0]:
                inside = not inside
    return inside


def point_segment_distance(p, a, b):
    dx, dy = b[0] - a[0], b[1] - a[1]
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / L2))
    ex, ey = a[0] + t * dx - p[0], a[1] + t * dy - p[1]
    return math.hypot(ex, ey)


def polygon_distance(u, v):
    """Euclidean distance between two closed polygons (0 when they meet or nest)."""
    nu, nv = len(u), len(v)
    for i in range(nu):
        for j in range(nv):
            if segments_cross(u[i], u[(i + 1) % nu], v[j], v[(j + 1) % nv]):
                return 0.0
    if point_in_polygon(u[0], v) or point_in_polygon(v[0], u):
        return 0.0
    d = float("inf")
    for p in u:
        for j in range(nv):
            d = min(d, point_segment_distance(p, v[j], v[(j + 1) % nv]))
    for p in v:
        for i in range(nu):
            d = min(d, point_segment_distance(p, u[i], u[(i + 1) % nu]))
    return d


def span(v):
    return max(math.hypot(a[0] - b[0], a[1] - b[1]) for a in v for b in v)


def min_edge(v):
    n = len(v)
    return min(math.hypot(v[(i + 1) % n][0] - v[i][0], v[(i + 1) % n][1] - v[i][1])
               for i in range(n))


# ------------------------------------------------------------------------------------------
# random shapes
# ------------------------------------------------------------------------------------------

def jittered_angles(rng, n):
    """n increasing angles round the circle, each within +-30 % of a slot of the even split."""
    base = rng.uniform(0.0, 2.0 * math.pi)
    slot = 2.0 * math.pi / n
    return [base + slot * (k + rng.uniform(-0.3, 0.3)) for k in range(n)]


def convex_candidate(rng, n, r):
    """Vertices on a slightly irregular circle: convex if the radii vary little."""
    return [(r * rng.uniform(0.85, 1.0) * math.cos(a), r * rng.uniform(0.85, 1.0) * math.sin(a))
            for a in jittered_angles(rng, n)]


def concave_candidate(rng, n, r):
    """Star-shaped about the origin with some vertices pulled in (notches).

    Even n: alternate tips and notches (a star of n/2 tips) or one or two notches; odd n:
    one or two notches on an otherwise convex outline.
    """
    angles = jittered_angles(rng, n)
    radii = [r * rng.uniform(0.85, 1.0) for _ in range(n)]
    if n % 2 == 0 and n >= 6 and rng.random() < 0.5:
        inner = rng.uniform(0.5, 0.7)
        for k in range(1, n, 2):
            radii[k] = r * inner
    else:
        count = 1 if n < 7 else rng.choice((1, 2))
        first = rng.randrange(n)
        picks = [first] if count == 1 else [first, (first + n // 2) % n]
        for k in picks:
            radii[k] = r * rng.uniform(0.45, 0.65)
    return [(rr * math.cos(a), rr * math.sin(a)) for rr, a in zip(radii, angles)]


def rounded(v):
    return [(round(x / ROUND) * ROUND, round(y / ROUND) * ROUND) for x, y in v]


def shape_ok(v, want_concave):
    if len(v) < 4 or len(v) > 10 or signed_area(v) <= 0.0 or not is_simple(v):
        return False
    angles = interior_angles(v)
    if abs(sum(angles) - (len(v) - 2) * math.pi) > 1e-6:
        return False  # not CCW / not simple
    reflex = [a for a in angles if a > math.pi + 1e-9]
    convex = [a for a in angles if a <= math.pi]
    if want_concave != bool(reflex):
        return False
    if min(convex) < math.radians(MIN_ANGLE_DEG):
        return False
    if want_concave and max(reflex) > math.radians(300.0):
        return False
    if min_edge(v) < MIN_EDGE:
        return False
    return SPAN_MIN <= span(v) <= SPAN_MAX


def make_shape(rng, n, want_concave):
    """A polygon (about its centroid, CCW, rounded) with n vertices and the wanted convexity."""
    for _ in range(10000):
        r = rng.uniform(0.85e-3, 1.4e-3)   # m, outer radius: spans of about 1.7-2.8 mm
        v = concave_candidate(rng, n, r) if want_concave else convex_candidate(rng, n, r)
        cx, cy = centroid(v)
        v = rounded([(x - cx, y - cy) for x, y in v])
        # the rounding moves the centroid by < 0.1 um; take it out again and round once more
        cx, cy = centroid(v)
        v = rounded([(x - cx, y - cy) for x, y in v])
        if shape_ok(v, want_concave):
            return v
    raise RuntimeError(f"no {'concave' if want_concave else 'convex'} {n}-gon found")


def solver_world(v, px, py):
    """The polygon as the solver places it: v recentred on its exact area centroid (the
    rounded coordinates leave it < ROUND off the origin), then moved to (px, py)."""
    cx, cy = centroid(v)
    return [(px + x - cx, py + y - cy) for x, y in v]


def rotate(v, theta):
    c, s = math.cos(theta), math.sin(theta)
    return [(c * x - s * y, s * x + c * y) for x, y in v]


# ------------------------------------------------------------------------------------------
# the set of 18
# ------------------------------------------------------------------------------------------

def generate(seed):
    rng = random.Random(seed)
    # 18 vertex counts covering 4..10, half convex and half concave, in a shuffled order.
    counts = [4, 5, 6, 7, 8, 9, 10, 4, 6]          # convex
    counts_cc = [5, 6, 7, 8, 9, 10, 6, 8, 10]      # concave
    kinds = [(n, False) for n in counts] + [(n, True) for n in counts_cc]
    rng.shuffle(kinds)
    placed = []   # (world vertices, body vertices, centroid, n, concave)
    for n, concave in kinds:
        body = make_shape(rng, n, concave)
        for _ in range(100000):
            theta = rng.uniform(0.0, 2.0 * math.pi)
            v = rounded(rotate(body, theta))
            cx, cy = centroid(v)
            v = rounded([(x - cx, y - cy) for x, y in v])
            if not shape_ok(v, concave):
                continue
            px = round(rng.uniform(0.0, LX) / ROUND) * ROUND
            py = round(rng.uniform(Y_MIN, Y_MAX) / ROUND) * ROUND
            world = solver_world(v, px, py)
            xs = [p[0] for p in world]
            ys = [p[1] for p in world]
            if min(xs) < WALL_GAP or max(xs) > LX - WALL_GAP:
                continue
            if min(ys) < Y_MIN - SPAN_MAX or max(ys) > LY - 2.0 * WALL_GAP:
                continue
            if all(polygon_distance(world, o[0]) >= GAP for o in placed):
                placed.append((world, v, (px, py), n, concave))
                break
        else:
            raise RuntimeError("could not place all polygons; try another seed")
    return placed


def verify(placed):
    """Re-check everything that goes into the file; raise on any violation."""
    assert len(placed) == N_PARTICLES
    for k, (world, v, (px, py), n, concave) in enumerate(placed):
        assert shape_ok(v, concave), k
        cx, cy = centroid(v)
        assert abs(cx) < ROUND and abs(cy) < ROUND, (k, cx, cy)
        assert world == solver_world(v, px, py), k
        xs = [p[0] for p in world]
        ys = [p[1] for p in world]
        assert WALL_GAP <= min(xs) and max(xs) <= LX - WALL_GAP, k
        assert 0.0 < min(ys) and max(ys) < LY, k
        for j in range(k):
            assert polygon_distance(world, placed[j][0]) >= GAP, (k, j)
    ns = sorted({p[3] for p in placed})
    assert ns[0] == 4 and ns[-1] == 10, ns


# ------------------------------------------------------------------------------------------
# the case file
# ------------------------------------------------------------------------------------------

CASE_HEAD = """\
# GENERATED FILE - do not edit by hand. Made by
#     python3 scripts/gen_18_polygons.py --seed {seed}
# (pure Python standard library; the same seed gives this same file).
#
# Multiple-particle sedimentation (paper §3.3, Fig. 14): 18 convex and concave polygons with
# 4-10 vertices, spans {smin:.2f}-{smax:.2f} mm (the DKT particles are 2 mm), ρ_s = 2750 kg/m³,
# released at rest in the upper part of a closed 2 × 8 cm box of water (ρ_f = 1000 kg/m³,
# ν = 1e-6 m²/s, h = 0.01 cm as the DKT case), fall and pile up on the bottom.
# Placement: centroids at y = {ymin:.1f}-{ymax:.1f} cm, every polygon ≥ {wall:.1f} mm from the side
# walls and ≥ {gap:.1f} h from every other polygon; convex corners ≥ {amin:.0f}°, edges ≥ {emin:.0f} h.
# Check a run with:
#   python3 scripts/check_case.py polygons18 out/sedimentation_18_polygons
#
# Deviation from "the same parameters as the DKT case", and why: these particles are much
# heavier (Δρ/ρ_f = 1.75, against 0.01 for DKT). A 2 mm particle then settles at about
# 0.2 m/s (2D drag balance: v² = (π/2)(Δρ/ρ_f) g d / c_D, c_D ≈ 1.2 at Re ≈ 400). With the DKT
# τ = 0.65 the time step is 5e-4 s and the lattice speed h/Δt only 0.2 m/s: the particles
# would move at Mach ≈ 1.7 and the run would stop on the Mach guard at once. Here
# τ = 0.515: Δt = (τ − ½) h²/(3ν) = 5e-5 s, h/Δt = 2 m/s, 0.2 m/s is 0.1 in lattice units,
# Mach ≈ 0.17. So close to τ = ½ the BGK operator is fragile; TRT with Λ = 1/4 (its most
# stable choice) is used instead.
#
# Mach limit 0.8 (the default is 0.3), and why: the particles fall at ≈ 0.18 m/s = Mach 0.16,
# and in their wakes the fluid moves at up to ≈ 1.8 × that (Re_p ≈ 400, d/h ≈ 20, grid
# Reynolds number u h/ν ≈ 18): the fluid peaks at Mach ≈ 0.45 while the particles fall, and
# at ≈ 0.65 next to the bottom when they land (checked every 10 steps), with density
# variations up to ≈ 15 %. That is not a blow-up (the peak follows the particle
# speed and does not grow; kernel, forcing iterations, marker spacing, BGK/TRT change it by
# < 5 %, τ closer to ½ is worse), but it is compressible: the case shows the robustness of
# the coupling, not an accurate flow. h = 0.005 cm with τ = 0.515 keeps the fluid below
# Mach 0.15 at 16 × the cost (--set domain.h=5e-5 --set limits.mach=0.3).
#
# End time: the paper shows 18 s. Every particle is on the pile by ≈ 0.8 s; at 1.5 s the
# largest speed is below 1e-4 m/s (check_case.py verifies that all speeds are small at the
# end; continue from the last checkpoint with a larger time.end if not).
#
# Derived (polylbm check): 200 × 800 cells, Δt = 5e-5 s, 30 000 steps to 1.5 s.
# SI units throughout; 2D masses, forces and stiffnesses are per unit depth.
name = "sedimentation_18_polygons"

[domain]
lx = {lx}          # m (200 cells)
ly = {ly}          # m (800 cells)
h = {h}         # m (the paper's 0.01 cm)

[fluid]
rho = 1000.0       # kg/m³
nu = 1.0e-6        # m²/s
tau = 0.515        # see above: τ = 0.65 would put the particles at Mach ≈ 1.7
collision = "trt"
magic = 0.25       # TRT Λ = 1/4: the most stable choice

[boundary]         # closed box: no-slip walls all round
left = {{ type = "wall" }}
right = {{ type = "wall" }}
bottom = {{ type = "wall" }}
top = {{ type = "wall" }}

[time]
end = 1.5

[limits]
mach = 0.8                   # see above: wakes ≈ 0.45, landings ≈ 0.65

[output]
interval = 0.25              # s between field snapshots
particle_interval = 5.0e-3   # s between particles.csv rows (every 100 steps)

[checkpoint]
interval = 0.5

[ibm]
kernel = "two_point"         # the paper's 4 surrounding nodes
marker_spacing = 1.0         # vertices + points on every edge, at most h apart
iterations = 1               # direct forcing, as the paper
internal_fluid = true

[dem]
# Hertz-type law of the paper (Eq. 5), F_n = k_n A^½ d, k_n in N/m³ per unit depth, with the
# DKT case's k_n = 1e7 (the issue: "other parameters as the DKT case"). The buoyant weights
# are W = 0.02-0.07 N/m (≈ 0.05 for a 2 mm particle): a 90° corner carrying W on a face of
# another particle sinks sqrt(W/(2 k_n)) = 5e-5 m (2.5 % of the size), more at the bottom of
# the pile. The overlap areas stay small: the largest of the run is 1-2 % of the smaller
# area, at a wall landing (t ≈ 0.39 s; `--set limits.max_overlap=0.02` ends normally, 0.01
# stops there), against the 5 % allowed. polylbm check gives n_sub = 46 DEM sub-steps per
# LBM step. (Until 2026-12-13 this case used k_n = 1e8 for shallower corners: n_sub = 453,
# and the resting pile's DEM took 4 times the fluid's time per step.)
contact_law = "hertz"
kn = 1.0e7                   # N/m³ (per unit depth), as the DKT case
kt = 1.0e6                   # N/m² tangential spring (per unit depth)
friction = 0.5               # Coulomb μ (not given by the paper): lets the pile come to rest
restitution = 0.3            # dissipative collisions (not given by the paper): idem
n_sub = "auto"               # from the critical DEM time step (polylbm check prints it)
dt_safety = 0.1
gravity = [0.0, -9.81]       # m/s²
fluid_density = 1000.0       # = fluid.rho: buoyant weight (ρ_s − ρ_f) A g
walls = {{ bottom = true, top = true, left = true, right = true }}
"""


def fmt(x):
    s = f"{x:.7f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def case_text(seed, placed):
    spans = [span(p[1]) for p in placed]
    ys = [p[2][1] for p in placed]
    out = [CASE_HEAD.format(
        seed=seed, smin=1e3 * min(spans), smax=1e3 * max(spans),
        ymin=100 * min(ys), ymax=100 * max(ys), wall=1e3 * WALL_GAP, gap=GAP / H,
        amin=MIN_ANGLE_DEG, emin=MIN_EDGE / H, lx=LX, ly=LY, h=H)]
    for k, (world, v, (px, py), n, concave) in enumerate(placed):
        verts = ", ".join(f"[{fmt(x)}, {fmt(y)}]" for x, y in v)
        out.append(
            f"\n[[particles]]   # {'concave' if concave else 'convex'} {n}-gon, "
            f"span {1e3 * span(v):.2f} mm, area {1e6 * signed_area(v):.3f} mm²\n"
            f"id = {k + 1}\n"
            f"shape = {{ kind = \"vertices\", vertices = [{verts}] }}\n"
            f"position = [{fmt(px)}, {fmt(py)}]   # m, area centroid\n"
            f"angle = 0.0                  # the vertices above are already rotated\n"
            f"density = {DENSITY}\n")
    return "".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True, help="random seed (integer)")
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.join(here, "..", "cases",
                                                  "sedimentation_18_polygons.toml"),
                    help="case file to write ('-' for standard output)")
    args = ap.parse_args(argv)
    placed = generate(args.seed)
    verify(placed)
    text = case_text(args.seed, placed)
    if args.out == "-":
        sys.stdout.write(text)
    else:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
        print(f"wrote {os.path.normpath(args.out)}: {len(placed)} polygons "
              f"({sum(p[4] for p in placed)} concave), seed {args.seed}", file=sys.stderr)


if __name__ == "__main__":
    main()
