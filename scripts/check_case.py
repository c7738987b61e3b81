#!/usr/bin/env python3
"""Check a polylbm run against the claims of the paper's benchmark cases.

    python3 scripts/check_case.py KIND OUTDIR [--compare OTHERDIR] [--plot PNG] [options]

KIND is one of
  sedimentation  single particle settling (cases/sedimentation_disk.toml, ..._polygon16.toml):
                 maximum particle Reynolds number against Glowinski et al. (2001) 17.27 and
                 Wan & Turek (2006) 17.42 (5 % of their mean 17.3). These references are
                 matched by Re_s = rho_s d |v_y|max / mu (particle density; = (rho_s/rho_f)
                 d |v_y|max / nu), not by the fluid-density Re_f = d |v_y|max / nu, which is
                 printed too (reference values / 1.25: 13.8-13.9). The
                 particle at rest on the bottom at the end; with --compare (the disk run):
                 the vertical positions of both runs within 2 % of the drop distance at all
                 common times.
  dkt            drafting-kissing-tumbling of two particles (cases/dkt_*.toml): kissing
                 (centre distance < 1.1 d) and tumbling (the upper particle passes below the
                 lower one) before --t-max (5 s); with --compare OTHERDIR (the disk run):
                 OUTDIR (polygons) tumbles earlier than OTHERDIR.
  polygons18     many particles settling (cases/sedimentation_18_polygons.toml): all at rest
                 at the end, none lost (all ids present, always inside the box), mass drift
                 from summary.json below 1e-10, the run ended normally.
  cylinder       Schaefer-Turek 2D-1 (cases/cylinder_schafer_turek.toml): c_D, c_L of the
                 fixed cylinder averaged over the last rows of particles.csv (--window),
                 Delta p between its front and back from the last fields file (the surface
                 pressure extrapolated from 2 h and 3 h outside, since the immersed boundary
                 smears it over about 2 h), against the featflow reference values.
  cylinder2d2    Schaefer-Turek 2D-2 (cases/cylinder_schafer_turek_2d2.toml), Re = 100:
                 once the shedding is periodic (successive lift maxima and periods agree
                 within --periodic-tol), over the whole periods after: c_D,max, c_L,max,
                 c_L,min (peaks interpolated by a parabola through the three samples
                 around each), St = f D/U_mean with f from the lift's upward zero crossings
                 (interpolated linearly, about the window's mean lift), and the lift's
                 asymmetry c_L,max + c_L,min, against the Schaefer-Turek ranges; the
                 asymmetry against that of the FEATFLOW reference solution (-0.0347: the
                 cylinder is 5 mm below the axis; --symmetry-about 0 for a centred one),
                 and each figure's deviation from that reference is printed.

OUTDIR holds the run's output: particles.csv (step,time,id,x,y,theta,vx,vy,omega,fx,fy,
torque; SI, forces per unit depth), summary.json and fields_<step>.h5 (rho (ny, nx) in
kg/m^3, u (ny, nx, 2) in m/s, attributes h, dt, time, origin_x, origin_y).

`check_case.py --self-test` runs every KIND on synthetic output directories (in a temporary
directory) that must pass or fail.

Every check prints one line "PASS|FAIL|INFO  name: measured ... reference ..."; the exit code
is 1 when any check fails, 2 when the data are missing or unreadable, 0 otherwise.
--plot PNG redraws the paper's figures of that kind (needs matplotlib).
"""

import argparse
import csv
import glob
import json
import math
import os
import re
import sys

import numpy as np

# ---- reference values ----
# Maximum particle Reynolds number of the single-disk benchmark (rho_s/rho_f = 1.25,
# nu = 0.1 cm^2/s). The values are reached with the *particle* density in Re,
# Re_s = rho_s d |v|max / mu: with the fluid density (Re_f = d |v|max / nu) the same runs give
# 17.3 / 1.25 = 13.8-13.9. Evidence (no primary-source text was at hand): the terminal-drag
# balance (steady confined drag of a fixed disk equals the buoyant weight at Re_f = 13.8-13.9,
# the unconfined Dennis & Chang 1970 drag at Re_f ~ 16.4), and the independent IB-LBM code of
# H. Jo (github.com/mulgae-life/iblbm-mechanism-resolved, rho = 1.25 run: Re 13.93 with rho_f,
# 17.42 with rho_s).
RE_GLOWINSKI = 17.27        # Glowinski et al. (2001), max particle Reynolds number (rho_s-based)
RE_WAN_TUREK = 17.42        # Wan & Turek (2006) (rho_s-based)
RE_REF = 17.3               # their mean, the target of the 5 % check (on Re_s)
CD_REF = 5.5795             # Schaefer & Turek 2D-1, featflow
CL_REF = 0.0106
DP_REF = 0.11752            # Pa
# Schaefer & Turek (1996) 2D-2 (Re = 100), Table 4: the ranges of the reference results
CD_MAX_RANGE_2D2 = (3.22, 3.24)
CL_MAX_RANGE_2D2 = (0.99, 1.01)
ST_RANGE_2D2 = (0.295, 0.305)
# The FEATFLOW reference solution of 2D-2 (Turek's group, TU Dortmund: the DFG benchmark
# results on the FEATFLOW benchmark pages, "dfg_benchmark2_re100", finest level, Q2/P1 in
# space): c_D,max 3.22739, c_L,max 0.98657, c_L peak-to-peak 2.00787 (so c_L,min
# -1.02130), St 0.30188. It lies below the 1996 c_L,max range, and its lift is not
# symmetric: the cylinder's centre is 5 mm below the channel's axis (y = 0.2 m of 0.41 m),
# so c_L,max + c_L,min = -0.0347 is physical, and the symmetry check is taken about it.
FEATFLOW_2D2 = dict(cd_max=3.22739, cl_max=0.98657, cl_min=0.98657 - 2.00787, st=0.30188)
SYMMETRY_2D2 = FEATFLOW_2D2["cl_max"] + FEATFLOW_2D2["cl_min"]

# ---- defaults per kind (the parameters of the cases in cases/) ----
DEFAULTS = {
    "sedimentation": dict(diameter=2.5e-3, nu=1.0e-5, rho_f=1000.0, rho_s=1250.0),
    "dkt": dict(diameter=2.0e-3, nu=1.0e-6, rho_f=1000.0),
    "polygons18": dict(diameter=3.0e-3, nu=1.0e-6, rho_f=1000.0),
    "cylinder": dict(diameter=0.1, nu=1.0e-3, rho_f=1.0, u_mean=0.2),
    "cylinder2d2": dict(diameter=0.1, nu=1.0e-3, rho_f=1.0, u_mean=1.0),
}


# Reading a run: the polylbm Python package of this repository (python/polylbm; installed
# with `pip install ./python`, or found beside this script).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))
from polylbm.reader import COLUMNS, DataError, read_summary  # noqa: E402
from polylbm.reader import read_particles_csv as read_particles  # noqa: E402


# ------------------------------------------------------------------------------------------
# reading a run
# ------------------------------------------------------------------------------------------

def field_files(outdir):
    files = glob.glob(os.path.join(outdir, "fields_*.h5"))

    def step(p):
        m = re.search(r"fields_(\d+)\.h5$", p)
        return int(m.group(1)) if m else -1
    return sorted((p for p in files if step(p) >= 0), key=step)


def read_last_fields(outdir):
    """(rho, u, attrs) of the last fields_<step>.h5, or None when there is none."""
    files = field_files(outdir)
    if not files:
        return None
    import h5py
    with h5py.File(files[-1], "r") as f:
        rho = np.asarray(f["rho"][...], dtype=float)
        u = np.asarray(f["u"][...], dtype=float)
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
    attrs["file"] = files[-1]
    for key in ("h", "dt"):
        if key not in attrs:
            raise DataError(f"{files[-1]}: attribute {key!r} missing")
    return rho, u, attrs


def box_from_fields(outdir):
    """(lx, ly) from the last fields file (nx h, ny h), or None."""
    last = read_last_fields(outdir)
    if last is None:
        return None
    rho, _, attrs = last
    ny, nx = rho.shape
    return nx * attrs["h"], ny * attrs["h"]


# ------------------------------------------------------------------------------------------
# reporting
# ------------------------------------------------------------------------------------------

class Report:
    def __init__(self):
        self.failed = 0

    def check(self, ok, name, text):
        print(f"{'PASS' if ok else 'FAIL'}  {name}: {text}")
        if not ok:
            self.failed += 1
        return ok

    @staticmethod
    def info(name, text):
        print(f"INFO  {name}: {text}")


def rel(a, b):
    return abs(a - b) / abs(b)


# ------------------------------------------------------------------------------------------
# sedimentation
# ------------------------------------------------------------------------------------------

def single_particle(parts, outdir):
    if len(parts) != 1:
        raise DataError(f"{outdir}: expected one particle, found ids {sorted(parts)}")
    return next(iter(parts.values()))


def check_sedimentation(args, rep):
    p = single_particle(read_particles(args.outdir), args.outdir)
    d, nu = args.diameter, args.nu
    k = int(np.argmax(np.abs(p["vy"])))
    vmax = abs(p["vy"][k])
    re_f = d * vmax / nu
    re = re_f * args.rho_s / args.rho_f   # Re_s = rho_s d |v|max / mu, the references' Re
    rep.info("sedimentation", f"d = {d:g} m, nu = {nu:g} m^2/s, |v_y|max = {vmax:.5g} m/s "
             f"at t = {p['time'][k]:.4g} s; Re_f = d |v|max / nu = {re_f:.3f}, "
             f"Re_s = (rho_s/rho_f) Re_f = {re:.3f} (rho_s = {args.rho_s:g}, rho_f = "
             f"{args.rho_f:g} kg/m^3)")
    tol = args.re_tol
    rep.check(rel(re, RE_REF) <= tol, "Re_max",
              f"Re_s {re:.3f} vs {RE_REF} (mean of the references): {100 * rel(re, RE_REF):.2f} % "
              f"(tolerance {100 * tol:g} %)")
    for name, ref in (("Glowinski et al. 2001", RE_GLOWINSKI), ("Wan & Turek 2006", RE_WAN_TUREK)):
        rep.check(rel(re, ref) <= tol, f"Re_max vs {name}",
                  f"Re_s {re:.3f} vs {ref}: {100 * (re - ref) / ref:+.2f} % "
                  f"(tolerance {100 * tol:g} %)")
    # at rest on the bottom at the end
    v_end = math.hypot(p["vx"][-1], p["vy"][-1])
    gap = p["y"][-1] - 0.5 * d
    rep.check(v_end <= 0.01 * vmax and gap <= 0.1 * d, "settled",
              f"at t = {p['time'][-1]:.4g} s: speed {v_end:.3g} m/s (limit 1 % of v_max = "
              f"{0.01 * vmax:.3g}), centroid {gap:.3g} m above y = d/2 (limit 0.1 d = "
              f"{0.1 * d:.3g})")
    if args.compare:
        q = single_particle(read_particles(args.compare), args.compare)
        drop = q["y"][0] - q["y"].min()
        t0, t1 = max(p["time"][0], q["time"][0]), min(p["time"][-1], q["time"][-1])
        t = p["time"][(p["time"] >= t0) & (p["time"] <= t1)]
        if drop <= 0 or t.size == 0:
            raise DataError("--compare: no common times or no drop in the reference run")
        dy = np.abs(p["y"][(p["time"] >= t0) & (p["time"] <= t1)] - np.interp(t, q["time"], q["y"]))
        j = int(np.argmax(dy))
        rep.check(dy[j] <= args.compare_tol * drop, "y vs compare run",
                  f"max |y - y_ref| = {dy[j]:.4g} m at t = {t[j]:.4g} s, "
                  f"{100 * dy[j] / drop:.2f} % of the reference drop {drop:.4g} m "
                  f"(tolerance {100 * args.compare_tol:g} %)")
        qk = int(np.argmax(np.abs(q["vy"])))
        rep.info("compare run", f"Re_s,max = {args.rho_s / args.rho_f * d * abs(q['vy'][qk]) / nu:.3f}, "
                 f"rotation at the end {p['theta'][-1]:.3g} vs {q['theta'][-1]:.3g} rad")
    if args.plot:
        plot_sedimentation(args, p)


def plot_sedimentation(args, p):
    plt = pyplot()
    runs = [(label(args.outdir), p)]
    if args.compare:
        runs.append((label(args.compare), single_particle(read_particles(args.compare),
                                                          args.compare)))
    fig, ax = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for name, r in runs:
        ax[0, 0].plot(r["time"], 100 * r["y"], label=name)
        ax[0, 1].plot(r["time"], r["theta"], label=name)
        ax[1, 0].plot(r["time"], 100 * r["vy"], label=name)
        ax[1, 1].plot(r["time"], r["fy"], label=name)
    ax[0, 0].set_ylabel("vertical position y (cm)")
    ax[0, 1].set_ylabel("rotation θ (rad)")
    ax[1, 0].set_ylabel("vertical velocity v_y (cm/s)")
    ax[1, 1].set_ylabel("drag F_y (N/m, per unit depth)")
    vref = RE_REF * args.nu / args.diameter * args.rho_f / args.rho_s
    ax[1, 0].axhline(-100 * vref, color="k", ls=":", lw=1, label=f"Re_s = {RE_REF}")
    for a in ax[1]:
        a.set_xlabel("t (s)")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("single-particle sedimentation (paper Fig. 5-8)")
    save(fig, args.plot)


# ------------------------------------------------------------------------------------------
# DKT
# ------------------------------------------------------------------------------------------

def dkt_events(parts, d, outdir):
    """(t, P1, P2, distance, t_kiss, t_tumble): P1 starts above P2."""
    if len(parts) != 2:
        raise DataError(f"{outdir}: expected two particles, found ids {sorted(parts)}")
    a, b = parts.values()
    n = min(a["time"].size, b["time"].size)
    if not np.allclose(a["time"][:n], b["time"][:n]):
        raise DataError(f"{outdir}: the two particles are not sampled at the same times")
    a = {k: v[:n] for k, v in a.items()}
    b = {k: v[:n] for k, v in b.items()}
    p1, p2 = (a, b) if a["y"][0] > b["y"][0] else (b, a)
    t = p1["time"]
    dist = np.hypot(p1["x"] - p2["x"], p1["y"] - p2["y"])
    kiss = np.nonzero(dist < 1.1 * d)[0]
    t_kiss = t[kiss[0]] if kiss.size else None
    tumble = np.nonzero(p1["y"] < p2["y"])[0]
    t_tumble = t[tumble[0]] if tumble.size else None
    return t, p1, p2, dist, t_kiss, t_tumble


def fmt_t(x):
    return "never" if x is None else f"t = {x:.4g} s"


def check_dkt(args, rep):
    d = args.diameter
    t, p1, p2, dist, t_kiss, t_tumble = dkt_events(read_particles(args.outdir), d, args.outdir)
    rep.info("dkt", f"P1 = id {int(p1['id'][0])} (upper), P2 = id {int(p2['id'][0])}, "
             f"d = {d:g} m, run to t = {t[-1]:.4g} s, closest approach {dist.min():.4g} m "
             f"({dist.min() / d:.3f} d)")
    rep.check(t_kiss is not None and t_kiss <= args.t_max, "kissing",
              f"centre distance < 1.1 d first at {fmt_t(t_kiss)} (must be <= {args.t_max} s)")
    rep.check(t_tumble is not None and t_tumble <= args.t_max, "tumbling",
              f"P1 below P2 first at {fmt_t(t_tumble)} (must be <= {args.t_max} s)")
    for name, when, window in (("kissing time", t_kiss, args.kiss_window),
                               ("tumbling time", t_tumble, args.tumble_window)):
        if window is not None:
            lo, hi = window
            rep.check(when is not None and lo <= when <= hi, name,
                      f"{fmt_t(when)} (window [{lo:g}, {hi:g}] s)")
    if args.compare:
        _, _, _, _, ck, ct = dkt_events(read_particles(args.compare), d, args.compare)
        rep.info("compare run", f"kissing at {fmt_t(ck)}, tumbling at {fmt_t(ct)}")
        ok = t_tumble is not None and (ct is None or t_tumble < ct)
        rep.check(ok, "tumbles earlier than compare run",
                  f"{label(args.outdir)} {fmt_t(t_tumble)} vs {label(args.compare)} {fmt_t(ct)}")
    if args.plot:
        plot_dkt(args)


def plot_dkt(args):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 5), sharex=True)
    runs = [args.outdir] + ([args.compare] if args.compare else [])
    styles = ["-", "--"]
    for k, outdir in enumerate(runs):
        _, p1, p2, _, _, _ = dkt_events(read_particles(outdir), args.diameter, outdir)
        for name, p, color in (("P1", p1, "C0"), ("P2", p2, "C3")):
            lab = f"{name} {label(outdir)}"
            ax[0].plot(p["time"], 100 * p["x"], styles[k % 2], color=color, label=lab)
            ax[1].plot(p["time"], 100 * p["y"], styles[k % 2], color=color, label=lab)
    ax[0].set_ylabel("horizontal position x (cm)")
    ax[1].set_ylabel("vertical position y (cm)")
    for a in ax:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("drafting-kissing-tumbling (paper Fig. 10)")
    save(fig, args.plot)


# ------------------------------------------------------------------------------------------
# 18 polygons
# ------------------------------------------------------------------------------------------

def check_polygons18(args, rep):
    parts = read_particles(args.outdir)
    summary = read_summary(args.outdir)
    box = box_from_fields(args.outdir)
    if args.box:
        box = tuple(args.box)
    if box is None:
        box = (0.02, 0.08)
        rep.info("box", "no fields file and no --box: assuming 0.02 x 0.08 m")
    lx, ly = box
    t_end = max(p["time"][-1] for p in parts.values())
    t_start = min(p["time"][0] for p in parts.values())
    ids0 = {pid for pid, p in parts.items() if p["time"][0] == t_start}
    ids_end = {pid for pid, p in parts.items() if p["time"][-1] == t_end}
    if args.expect is not None:
        rep.check(len(ids0) == args.expect, "particle count",
                  f"{len(ids0)} at the start (expected {args.expect})")
    lost = sorted(ids0 - ids_end)
    rep.check(not lost, "none lost (ids)",
              f"{len(ids_end)} of {len(ids0)} ids present at t = {t_end:.4g} s"
              + (f"; missing {lost}" if lost else ""))
    outside = []
    for pid, p in sorted(parts.items()):
        bad = (p["x"] < 0) | (p["x"] > lx) | (p["y"] < 0) | (p["y"] > ly) \
            | ~np.isfinite(p["x"]) | ~np.isfinite(p["y"])
        if bad.any():
            outside.append((pid, p["time"][np.argmax(bad)]))
    rep.check(not outside, "none lost (inside the box)",
              f"centroids inside [0, {lx:g}] x [0, {ly:g}] m at all times"
              + ("" if not outside else "; left it: " + ", ".join(
                  f"id {i} at t = {tt:.4g} s" for i, tt in outside)))
    speeds = {}
    for pid in ids_end:
        p = parts[pid]
        speeds[pid] = math.hypot(p["vx"][-1], p["vy"][-1]) + abs(p["omega"][-1]) * args.radius
    worst = max(speeds, key=speeds.get)
    vmax_run = max(np.max(np.hypot(p["vx"], p["vy"])) for p in parts.values())
    rep.check(speeds[worst] <= args.settle_speed, "all settled",
              f"largest |v| + |omega| r at t = {t_end:.4g} s: {speeds[worst]:.3g} m/s (id "
              f"{worst}; limit {args.settle_speed:g} m/s, r = {args.radius:g} m); the fastest "
              f"speed of the run was {vmax_run:.3g} m/s")
    drift = summary.get("mass_drift")
    rep.check(drift is not None and abs(drift) < 1e-10, "mass drift",
              f"{drift!r} from summary.json (limit 1e-10)")
    rep.check(bool(summary.get("ended_normally")), "ended normally",
              f"summary.json ended_normally = {summary.get('ended_normally')!r}"
              + (f" ({summary['message']})" if summary.get("message") else ""))
    if args.plot:
        plot_polygons18(args, parts)


def plot_polygons18(args, parts):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 5))
    for pid, p in sorted(parts.items()):
        ax[0].plot(p["time"], 100 * p["y"], lw=0.8)
        sp = np.hypot(p["vx"], p["vy"])
        ax[1].semilogy(p["time"], np.maximum(sp, 1e-9), lw=0.8)
    ax[1].axhline(args.settle_speed, color="k", ls=":", label="settling threshold")
    ax[0].set_ylabel("vertical position y (cm)")
    ax[1].set_ylabel("speed |v| (m/s)")
    for a in ax:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
    ax[1].legend(fontsize=8)
    fig.suptitle(f"{len(parts)}-polygon sedimentation (paper Fig. 14)")
    save(fig, args.plot)


# ------------------------------------------------------------------------------------------
# Schaefer-Turek cylinder
# ------------------------------------------------------------------------------------------

def bilinear(field, attrs, x, y):
    """Value of a cell-centred (ny, nx) field at (x, y) m."""
    h = attrs["h"]
    ox = attrs.get("origin_x", 0.5 * h)
    oy = attrs.get("origin_y", 0.5 * h)
    ny, nx = field.shape
    fx, fy = (x - ox) / h, (y - oy) / h
    i0 = int(math.floor(fx))
    j0 = int(math.floor(fy))
    if not (0 <= i0 < nx - 1 and 0 <= j0 < ny - 1):
        raise DataError(f"point ({x}, {y}) m is outside the field")
    sx, sy = fx - i0, fy - j0
    return ((1 - sx) * (1 - sy) * field[j0, i0] + sx * (1 - sy) * field[j0, i0 + 1]
            + (1 - sx) * sy * field[j0 + 1, i0] + sx * sy * field[j0 + 1, i0 + 1])


def cylinder_coefficients(args, parts):
    if args.id is not None:
        if args.id not in parts:
            raise DataError(f"particle id {args.id} not in particles.csv")
        p = parts[args.id]
    else:
        p = single_particle(parts, args.outdir)
    scale = 2.0 / (args.rho_f * args.u_mean ** 2 * args.diameter)
    return p, scale * p["fx"], scale * p["fy"]


def check_cylinder(args, rep):
    parts = read_particles(args.outdir)
    p, cd, cl = cylinder_coefficients(args, parts)
    t = p["time"]
    t0 = t[-1] - args.window * (t[-1] - t[0])
    w = t >= t0
    cd_m, cl_m = float(np.mean(cd[w])), float(np.mean(cl[w]))
    rep.info("cylinder", f"rho = {args.rho_f:g} kg/m^3, U_mean = {args.u_mean:g} m/s, "
             f"D = {args.diameter:g} m; mean over the last {w.sum()} rows "
             f"(t = {t[w][0]:.4g}-{t[-1]:.4g} s)")
    rep.check(rel(cd_m, CD_REF) <= args.cd_tol, "c_D",
              f"{cd_m:.4f} vs {CD_REF}: {100 * (cd_m - CD_REF) / CD_REF:+.2f} % "
              f"(tolerance {100 * args.cd_tol:g} %)")
    rep.info("c_L", f"{cl_m:.4f} vs {CL_REF} (difference {cl_m - CL_REF:+.4f}; not checked: "
             "the lift is small and sensitive to the resolution)")
    spread = float(np.max(cd[w]) - np.min(cd[w]))
    rep.check(spread <= 0.01 * abs(cd_m), "steady",
              f"c_D varies by {spread:.3g} ({100 * spread / abs(cd_m):.2f} %) over the window "
              "(limit 1 %)")
    last = read_last_fields(args.outdir)
    if last is None:
        rep.check(False, "Delta p", f"no fields_<step>.h5 in {args.outdir}")
    else:
        rho, _, attrs = last
        c = attrs["h"] / attrs["dt"]
        h = attrs["h"]
        pressure = (rho / args.rho_f - 1.0) * args.rho_f * c * c / 3.0
        centre = (p["x"][-1], p["y"][-1])

        def surface_p(pt):
            """p at a surface point, extrapolated linearly from the fluid side (2 h and 3 h
            out along the normal): the diffuse interface of the IBM kernel smears p over the
            inside and outside within about 2 h of the surface."""
            nx_, ny_ = pt[0] - centre[0], pt[1] - centre[1]
            nn = math.hypot(nx_, ny_)
            nx_, ny_ = nx_ / nn, ny_ / nn
            p2 = bilinear(pressure, attrs, pt[0] + 2 * h * nx_, pt[1] + 2 * h * ny_)
            p3 = bilinear(pressure, attrs, pt[0] + 3 * h * nx_, pt[1] + 3 * h * ny_)
            return p2 + 2.0 * (p2 - p3), p2

        (pf, pf2), (pb, pb2) = surface_p(args.front), surface_p(args.back)
        dp = pf - pb
        where = (f"{os.path.basename(attrs['file'])}, t = {attrs.get('time', float('nan')):.4g} s")
        rep.check(rel(dp, DP_REF) <= args.dp_tol, "Delta p",
                  f"p{tuple(args.front)} - p{tuple(args.back)} = {dp:.5f} Pa vs {DP_REF} Pa: "
                  f"{100 * (dp - DP_REF) / DP_REF:+.2f} % (tolerance {100 * args.dp_tol:g} %; "
                  f"extrapolated from 2 h and 3 h outside; {where})")
        raw = bilinear(pressure, attrs, *args.front) - bilinear(pressure, attrs, *args.back)
        rep.info("Delta p, other readings",
                 f"2 h outside {pf2 - pb2:.5f} Pa; interpolated at the points themselves "
                 f"{raw:.5f} Pa (inside the smeared interface, biased low)")
    if args.plot:
        plot_cylinder(args, p, cd, cl)


def plot_cylinder(args, p, cd, cl):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5), sharex=True)
    ax[0].plot(p["time"], cd, label=label(args.outdir))
    ax[0].axhline(CD_REF, color="k", ls=":", label=f"featflow {CD_REF}")
    ax[0].set_ylabel("drag coefficient c_D")
    ax[1].plot(p["time"], cl, label=label(args.outdir))
    ax[1].axhline(CL_REF, color="k", ls=":", label=f"featflow {CL_REF}")
    ax[1].set_ylabel("lift coefficient c_L")
    for a in ax:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_ylim(CD_REF * 0.8, CD_REF * 1.2)
    fig.suptitle("Schäfer-Turek 2D-1: drag and lift")
    save(fig, args.plot)


# ------------------------------------------------------------------------------------------
# cylinder 2D-2 (periodic shedding)
# ------------------------------------------------------------------------------------------

def interpolated_peaks(t, y, sign=1.0):
    """Local extrema of `sign * y` (maxima for +1, minima for -1) as (times, values), each
    refined by the parabola through the sample and its two neighbours (vertex of the
    parabola; the sampling error of a peak falls from O(dt) to O(dt^3))."""
    z = sign * np.asarray(y, float)
    k = np.nonzero((z[1:-1] > z[:-2]) & (z[1:-1] >= z[2:]))[0] + 1
    a, b, c = z[k - 1], z[k], z[k + 1]
    den = a - 2.0 * b + c
    off = np.where(den != 0.0, 0.5 * (a - c) / np.where(den != 0.0, den, 1.0), 0.0)
    dt = 0.5 * (t[k + 1] - t[k - 1])
    return t[k] + off * dt, sign * (b - 0.25 * (a - c) * off)


def upward_crossings(t, y, level):
    """Times where y crosses `level` upwards, interpolated linearly between samples."""
    z = np.asarray(y, float) - level
    k = np.nonzero((z[:-1] < 0.0) & (z[1:] >= 0.0))[0]
    return t[k] - z[k] * (t[k + 1] - t[k]) / (z[k + 1] - z[k])


def periodic_window(tmax, vmax, tol, min_periods):
    """The whole periods over which the lift is periodic: from the first lift maximum after
    which every two successive maxima differ by at most `tol` and every two successive
    periods by at most the fraction `tol`, to the last maximum. Returns (t0, t1, periods)
    or None when fewer than `min_periods` such periods follow."""
    n = len(tmax)
    if n < min_periods + 2:
        return None
    per = np.diff(tmax)
    ok_amp = np.abs(np.diff(vmax)) <= tol                       # pairs (i, i+1)
    ok_per = np.r_[np.abs(np.diff(per)) <= tol * per[1:], True]  # periods (i, i+1)
    good = ok_amp & ok_per
    start = n - 1
    while start > 0 and good[start - 1]:
        start -= 1
    periods = n - 1 - start
    if periods < min_periods:
        return None
    return tmax[start], tmax[-1], periods


def check_cylinder2d2(args, rep):
    parts = read_particles(args.outdir)
    p, cd, cl = cylinder_coefficients(args, parts)
    t = np.asarray(p["time"], float)
    if len(t) < 10:
        raise DataError(f"{args.outdir}: too few rows in particles.csv ({len(t)})")
    tmax, vmax = interpolated_peaks(t, cl, +1.0)
    rep.info("cylinder2d2", f"rho = {args.rho_f:g} kg/m^3, U_mean = {args.u_mean:g} m/s, "
             f"D = {args.diameter:g} m; {len(t)} rows, t = {t[0]:.4g}-{t[-1]:.4g} s, "
             f"{len(tmax)} lift maxima")
    win = periodic_window(tmax, vmax, args.periodic_tol, args.min_periods)
    if not rep.check(win is not None, "periodic",
                     f"at least {args.min_periods} whole periods with successive lift maxima "
                     f"within {args.periodic_tol:g} and periods within "
                     f"{100 * args.periodic_tol:g} %" + ("" if win is not None else
                     f" not found (last maxima: {', '.join(f'{v:.4f}' for v in vmax[-5:])})")):
        if args.plot:
            plot_cylinder2d2(args, t, cd, cl, None)
        return
    t0, t1, periods = win
    w = (t >= t0) & (t <= t1)
    rep.info("window", f"t = {t0:.4f}-{t1:.4f} s, {periods} whole periods "
             f"(~{w.sum() / periods:.0f} samples per period)")
    sel = lambda tt: (tt >= t0) & (tt <= t1)  # noqa: E731
    cl_max = float(np.max(vmax[sel(tmax)]))
    tmin, vmin = interpolated_peaks(t, cl, -1.0)
    cl_min = float(np.min(vmin[sel(tmin)])) if np.any(sel(tmin)) else float(np.min(cl[w]))
    tdm, vdm = interpolated_peaks(t, cd, +1.0)
    cd_max = float(np.max(vdm[sel(tdm)])) if np.any(sel(tdm)) else float(np.max(cd[w]))
    level = float(np.mean(cl[w]))
    up = upward_crossings(t[w], cl[w], level)
    if len(up) < 2:
        rep.check(False, "St", "fewer than two upward zero crossings of the lift in the window")
        return
    period = (up[-1] - up[0]) / (len(up) - 1)
    st = args.diameter / (period * args.u_mean)
    st_peaks = args.diameter / (float(np.mean(np.diff(tmax[sel(tmax)]))) * args.u_mean)

    def in_range(v, r):
        return r[0] <= v <= r[1]

    lo, hi = args.cd_max_range
    rep.check(in_range(cd_max, args.cd_max_range), "c_D,max",
              f"{cd_max:.4f} in [{lo:g}, {hi:g}]?")
    lo, hi = args.cl_max_range
    rep.check(in_range(cl_max, args.cl_max_range), "c_L,max",
              f"{cl_max:.4f} in [{lo:g}, {hi:g}]?")
    rep.info("c_L,min", f"{cl_min:.4f}; mean c_L {level:+.4f}, mean c_D "
             f"{float(np.mean(cd[w])):.4f}")
    asym = cl_max + cl_min
    rep.check(abs(asym - args.symmetry_about) <= args.symmetry_tol, "symmetry",
              f"c_L,max + c_L,min = {asym:+.4f}, {asym - args.symmetry_about:+.4f} from "
              f"{args.symmetry_about:+.4f} (limit {args.symmetry_tol:g})")
    lo, hi = args.st_range
    rep.check(in_range(st, args.st_range), "St",
              f"{st:.4f} in [{lo:g}, {hi:g}]? (f = {1.0 / period:.4f} Hz from {len(up)} "
              f"upward crossings; from the maxima' spacing {st_peaks:.4f})")
    ref = FEATFLOW_2D2
    rep.info("FEATFLOW", "against the reference solution: " + ", ".join(
        f"{name} {v:.4f} ({100 * (v / ref[key] - 1):+.2f} %)"
        for name, key, v in (("c_D,max", "cd_max", cd_max), ("c_L,max", "cl_max", cl_max),
                             ("c_L,min", "cl_min", cl_min), ("St", "st", st))))
    if args.plot:
        plot_cylinder2d2(args, t, cd, cl, (t0, t1))


def plot_cylinder2d2(args, t, cd, cl, window):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(t, cd, lw=0.8, label=label(args.outdir))
    ax[0].axhspan(*args.cd_max_range, color="k", alpha=0.2, label="c_D,max range")
    ax[0].set_ylabel("drag coefficient c_D")
    ax[1].plot(t, cl, lw=0.8, label=label(args.outdir))
    ax[1].axhspan(*args.cl_max_range, color="k", alpha=0.2, label="c_L,max range")
    ax[1].set_ylabel("lift coefficient c_L")
    ax[1].set_xlabel("t (s)")
    for a in ax:
        if window is not None:
            a.axvspan(*window, color="tab:green", alpha=0.1)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("Schäfer-Turek 2D-2: drag and lift (analysis window shaded)")
    save(fig, args.plot)


# ------------------------------------------------------------------------------------------
# time-dependent driving and absorbing layers (issue #22, items 3-4)
# ------------------------------------------------------------------------------------------

WAVE_DEFAULTS = {
    "sound": dict(diameter=0.1, nu=1.0e-3, rho_f=1.0),
    "inlet_phase": {},
}
DEFAULTS.update(WAVE_DEFAULTS)


def add_wave_args(ap):
    ap.add_argument("--u", type=float, default=0.4,
                    help="sound: the inflow velocity U, m/s (0.4)")
    ap.add_argument("--after", type=float, default=20.0,
                    help="sound: the window starts at this many D/U (20)")
    ap.add_argument("--osc-tol", type=float, default=0.005,
                    help="sound: largest |c_D - trend| / mean c_D over the window (0.005)")
    ap.add_argument("--probe-x", type=float,
                    help="inlet_phase: x of the probe, m (default: the domain's middle)")
    ap.add_argument("--periods", type=int, default=2,
                    help="inlet_phase: whole periods fitted at the end of the run (2)")
    ap.add_argument("--phase-tol", type=float, default=0.01,
                    help="inlet_phase: phase tolerance, rad (0.01)")
    ap.add_argument("--amp-tol", type=float, default=0.01,
                    help="inlet_phase: relative tolerance of the amplitude and the mean (0.01)")


def sound_oscillation(t, cd, t0):
    """(mean, detrended half-amplitude, raw half-range, rows) of c_D over t >= t0. The
    trend is the least-squares quadratic in t over the window: at Re = 40 the steady wake
    still lengthens slowly after 20 D/U (c_D drifts by ~1 %), which is flow, not sound; what
    is left around the trend is the ringing."""
    w = t >= t0
    if w.sum() < 10:
        raise DataError(f"only {w.sum()} rows after t = {t0:.4g} s: run longer")
    tw, cw = t[w], cd[w]
    mean = float(np.mean(cw))
    trend = np.polyval(np.polyfit(tw, cw, 2), tw)
    return (mean, float(np.max(np.abs(cw - trend))) / abs(mean),
            float(np.max(cw) - np.min(cw)) / 2.0 / abs(mean), int(w.sum()))


def check_sound(args, rep):
    parts = read_particles(args.outdir)
    p = single_particle(parts, args.outdir)
    cd = 2.0 * p["fx"] / (args.rho_f * args.u ** 2 * args.diameter)
    t = p["time"]
    t0 = args.after * args.diameter / args.u
    mean, osc, raw, n = sound_oscillation(t, cd, t0)
    rep.info("sound", f"c_D = 2 F_x/(rho U^2 D), U = {args.u:g} m/s, D = {args.diameter:g} m; "
             f"{n} rows from t = {t0:.4g} s ({args.after:g} D/U) to {t[-1]:.4g} s "
             f"({t[-1] * args.u / args.diameter:.4g} D/U); mean c_D = {mean:.4f}")
    rep.info("raw range", f"(max - min)/2 = +-{100 * raw:.3f} % of the mean (trend included)")
    rep.check(osc <= args.osc_tol, "oscillation",
              f"max |c_D - quadratic trend| = +-{100 * osc:.3f} % of the mean "
              f"(limit +-{100 * args.osc_tol:g} %)")


def case_of_fields(path):
    """The case text (TOML) stored in a fields file, parsed."""
    import h5py
    import tomllib
    with h5py.File(path, "r") as f:
        n = int(f.attrs.get("case_parts", 1))
        text = "".join(_str(f.attrs["case" if k == 0 else f"case_{k}"]) for k in range(n))
    return tomllib.loads(text)


def _str(v):
    return v.decode() if isinstance(v, bytes) else str(v)


def fit_sine(t, u, omega):
    """Least squares u = c + a sin(wt) + b cos(wt): (c, amplitude, phase) with
    u = c + A sin(wt + phase)."""
    m = np.column_stack([np.ones_like(t), np.sin(omega * t), np.cos(omega * t)])
    c, a, b = np.linalg.lstsq(m, u, rcond=None)[0]
    return float(c), float(math.hypot(a, b)), float(math.atan2(b, a))


def check_inlet_phase(args, rep):
    files = field_files(args.outdir)
    if len(files) < 8:
        raise DataError(f"{args.outdir}: {len(files)} fields files; the check needs a series")
    case = case_of_fields(files[-1])
    left = case.get("boundary", {}).get("left", {})
    wave = left.get("waveform")
    if left.get("type") != "velocity_inlet" or not wave or wave.get("kind") != "sine":
        raise DataError("the case's boundary.left is not a velocity_inlet with a sine waveform")
    u_in = float(left["velocity"][0])
    period, phase = float(wave["period"]), float(wave.get("phase", 0.0))
    mean, amp = float(wave.get("mean", 0.0)), float(wave["amplitude"])
    omega = 2.0 * math.pi / period
    import h5py
    ts, us = [], []
    attrs = None
    for path in files:
        with h5py.File(path, "r") as f:
            attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
            u = np.asarray(f["u"][...], dtype=float)
        nx = u.shape[1]
        h = attrs["h"]
        x = args.probe_x if args.probe_x is not None else 0.5 * nx * h
        i = min(nx - 1, max(0, int(x / h)))
        ts.append(attrs["time"])
        us.append(float(np.mean(u[:, i, 0])))
    t, u = np.array(ts), np.array(us)
    w = t >= t[-1] - args.periods * period - 1e-9 * period
    if w.sum() < 8 or t[-1] - t[w][0] < args.periods * period * (1 - 1e-9):
        raise DataError(f"the run covers less than {args.periods} period(s) of {period:g} s")
    c, a, ph = fit_sine(t[w], u[w], omega)
    xc = (i + 0.5) * h
    length = nx * h
    cs = attrs["h"] / attrs["dt"] / math.sqrt(3.0)
    k = omega / cs
    gain = math.cos(k * (length - xc)) / math.cos(k * length)
    want_a = abs(u_in * amp) * gain
    dphi = math.remainder(ph - phase, 2.0 * math.pi)
    rep.info("inlet_phase", f"u_x at x = {xc:g} m (cell {i}, mean over the rows), "
             f"{w.sum()} snapshots over the last {args.periods} period(s) of {period:g} s; "
             f"inlet U (mean {mean:g} + {amp:g} sin(wt + {phase:g})), U = {u_in:g} m/s")
    rep.check(abs(dphi) <= args.phase_tol, "phase",
              f"{ph:.5f} rad vs the inlet's {phase:g} rad: {dphi:+.5f} rad "
              f"(tolerance {args.phase_tol:g} rad; incompressible plug: in phase)")
    rep.check(rel(a, want_a) <= args.amp_tol, "amplitude",
              f"{a:.6g} m/s vs {want_a:.6g} m/s = |U amplitude| cos(k(L - x))/cos(kL), "
              f"kL = {k * length:.4f}: {100 * (a - want_a) / want_a:+.3f} % "
              f"(tolerance {100 * args.amp_tol:g} %)")
    rep.check(rel(c, u_in * mean) <= args.amp_tol, "mean",
              f"{c:.6g} m/s vs U mean = {u_in * mean:.6g} m/s: "
              f"{100 * (c - u_in * mean) / (u_in * mean):+.3f} %")


WAVE_CHECKS = {"sound": check_sound, "inlet_phase": check_inlet_phase}


def self_test_wave(j, _run):
    """Synthetic runs for sound (called by self_test): (kind, dir, extra args, expected
    exit code). A slow drift with a 0.2 % ring passes, a 5 % ring fails. inlet_phase needs
    a series of fields files with the case text: tests/womersley.rs runs it on the case."""
    t = np.arange(0.0, 10.0, 0.0125)
    drift = 1.6 + 0.1 * np.exp(-t / 3.0)
    for name, ring in (("quiet", 0.002), ("ringing", 0.05)):
        cd = drift * (1.0 + ring * np.sin(2 * np.pi * t / 0.3) * np.exp(-t / 50.0))
        fx = cd * 0.5 * 1.0 * 0.4 ** 2 * 0.1
        rows = [dict(step=k, time=tk, id=1, fx=f) for k, (tk, f) in enumerate(zip(t, fx))]
        _write_run(j(name), rows)
    return [("sound", j("quiet"), [], 0), ("sound", j("ringing"), [], 1)]


# ------------------------------------------------------------------------------------------
# self-test on synthetic runs
# ------------------------------------------------------------------------------------------

def _write_run(outdir, rows, summary=None, fields=None):
    """A fake output directory: particles.csv rows (dicts), summary.json, one fields file."""
    os.makedirs(outdir, exist_ok=True)
    with open(os.path.join(outdir, "particles.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([r.get(c, 0.0) if c not in ("step", "id") else int(r[c]) for c in COLUMNS])
    with open(os.path.join(outdir, "summary.json"), "w") as f:
        json.dump(summary or {"case_name": "synthetic", "mass_drift": 1e-14,
                              "ended_normally": True}, f)
    if fields is not None:
        import h5py
        rho, attrs = fields
        ny, nx = rho.shape
        with h5py.File(os.path.join(outdir, f"fields_{int(attrs['step']):08d}.h5"), "w") as f:
            f["rho"] = rho
            f["u"] = np.zeros((ny, nx, 2))
            for k, v in attrs.items():
                f.attrs[k] = v


def _fake_sedimentation(outdir, re_max, wobble=0.0, basis="rho_s"):
    """A settling run whose maximum Re is `re_max` on the `basis` ("rho_s" or "rho_f")."""
    dflt = DEFAULTS["sedimentation"]
    d, nu = dflt["diameter"], dflt["nu"]
    vt = re_max * nu / d * (dflt["rho_f"] / dflt["rho_s"] if basis == "rho_s" else 1.0)
    rows, y, dt = [], 0.04, 1e-3
    for k in range(1001):
        t = k * dt
        v = -vt * (1.0 - math.exp(-t / 0.05)) * (1.0 + wobble * math.sin(20 * t))
        if k:
            y = max(y + v * dt, 0.5 * d + 1e-6)
        if y <= 0.5 * d + 1e-6:
            v = 0.0
        rows.append(dict(step=20 * k, time=t, id=1, x=0.01, y=y, vy=v, theta=1e-4 * t,
                         fy=0.0118 * (1.0 - math.exp(-t / 0.05))))
    _write_run(outdir, rows)


def _fake_dkt(outdir, t_kiss, t_tumble):
    d = DEFAULTS["dkt"]["diameter"]
    rows = []
    for k in range(501):
        t = 0.01 * k
        y2 = 0.068 - 0.01 * t
        if t < t_kiss:
            dy, dx = 0.004 - (0.004 - 1.05 * d) * t / t_kiss, 1e-5
        else:
            phi = min(math.pi, 0.5 * math.pi * (t - t_kiss) / (t_tumble - t_kiss))
            r = 1.05 * d + 0.001 * (t - t_kiss)
            dy, dx = r * math.cos(phi), r * math.sin(phi)
        rows.append(dict(step=20 * k, time=t, id=1, x=0.01 + dx, y=y2 + dy, vy=-0.01))
        rows.append(dict(step=20 * k, time=t, id=2, x=0.01, y=y2, vy=-0.01))
    _write_run(outdir, rows)


def _fake_polygons18(outdir, lose=False, moving=False):
    rows = []
    for k in range(401):
        t = 0.01 * k
        for i in range(18):
            if lose and i == 17 and k > 200:
                continue
            y_rest = 0.002 + 0.0025 * (i // 6)
            y0 = 0.05 + 0.001 * i
            tau = 0.3
            y = y_rest + (y0 - y_rest) * math.exp(-t / tau)
            vy = -(y0 - y_rest) / tau * math.exp(-t / tau) - (0.01 if moving and i == 3 else 0)
            rows.append(dict(step=100 * k, time=t, id=i + 1, x=0.002 + 0.003 * (i % 6),
                             y=y, vy=vy))
    h = 1e-4
    _write_run(outdir, rows, fields=(np.full((800, 200), 1000.0),
                                     dict(h=h, dt=5e-5, step=80000, time=4.0,
                                          origin_x=h / 2, origin_y=h / 2)))


def _fake_cylinder(outdir, cd, cl, dp):
    u, dd, rho_f = 0.2, 0.1, 1.0
    rows = []
    for k in range(801):
        t = 0.05 * k
        osc = 0.05 * math.exp(-t / 3.0) * math.sin(2 * math.pi * t / 3.8)
        rows.append(dict(step=80 * k, time=t, id=1, x=0.2, y=0.2,
                         fx=0.5 * rho_f * u * u * dd * cd * (1 + osc),
                         fy=0.5 * rho_f * u * u * dd * cl))
    h, dt = 2.5e-3, 6.25e-4
    c = h / dt
    x = h / 2 + h * np.arange(880)
    p = dp * 0.5 * (1.0 - np.tanh((x - 0.2) / 0.01)) + 0.01 * (2.2 - x)
    rho = np.tile(rho_f * (1.0 + 3.0 * p / (rho_f * c * c)), (164, 1))
    _write_run(outdir, rows, fields=(rho, dict(h=h, dt=dt, step=64000, time=40.0,
                                               origin_x=h / 2, origin_y=h / 2)))


def _fake_cylinder2d2(outdir, cl_amp, st=0.3, cl_off=0.0, grow=1.0, cd_max=3.23):
    """A shedding run: the lift grows to amplitude `cl_amp` about `cl_off` (e-folding time
    `grow` s; large: still growing at the end), St = `st`, the drag oscillating at twice
    the frequency up to `cd_max`; sampled every 2 ms like the case."""
    u, dd, rho_f = 1.0, 0.1, 1.0
    f = st * u / dd
    rows = []
    for k in range(4001):
        t = 0.002 * k
        a = 1.0 - math.exp(-t / grow) if grow < 1.0 else min(1.0, t / 8.0) ** 2
        cl = cl_off + cl_amp * a * math.sin(2 * math.pi * f * t + 0.3)
        cd = cd_max - 0.03 - 0.03 * a * math.cos(4 * math.pi * f * t + 0.7)
        rows.append(dict(step=12 * k, time=t, id=1, x=0.2, y=0.2,
                         fx=0.5 * rho_f * u * u * dd * cd, fy=0.5 * rho_f * u * u * dd * cl))
    _write_run(outdir, rows)


def self_test():
    """Run every KIND on synthetic runs that must pass and on ones that must fail."""
    import tempfile
    import contextlib
    import io
    tmp = tempfile.mkdtemp(prefix="check_case_selftest_")
    j = lambda name: os.path.join(tmp, name)  # noqa: E731
    _fake_sedimentation(j("disk"), 17.3)
    _fake_sedimentation(j("poly16"), 17.35, wobble=0.002)
    _fake_sedimentation(j("fast"), 18.6)
    # Re_f = 17.3 is Re_s = 21.6: the old reading of the references must fail now
    _fake_sedimentation(j("fluid_basis"), 17.3, basis="rho_f")
    _fake_sedimentation(j("rf13.8"), 13.8, basis="rho_f")   # = Re_s 17.25: passes
    _fake_dkt(j("dkt_disks"), 1.5, 2.0)
    _fake_dkt(j("dkt_octagons"), 0.9, 1.2)
    _fake_dkt(j("dkt_late"), 4.0, 5.5)
    _fake_polygons18(j("p18"))
    _fake_polygons18(j("p18_lost"), lose=True)
    _fake_polygons18(j("p18_moving"), moving=True)
    _fake_cylinder(j("cyl"), 5.60, 0.011, 0.1180)
    _fake_cylinder(j("cyl_bad"), 5.90, 0.011, 0.1180)
    _fake_cylinder2d2(j("st2"), 1.01, cl_off=0.5 * SYMMETRY_2D2, grow=0.5)
    _fake_cylinder2d2(j("st2_centred"), 1.0, grow=0.5)
    _fake_cylinder2d2(j("st2_low"), 0.964, cl_off=-0.016, grow=0.5)
    _fake_cylinder2d2(j("st2_skew"), 1.0, cl_off=+0.012, grow=0.5)
    _fake_cylinder2d2(j("st2_slow"), 1.0, st=0.31, grow=0.5)
    _fake_cylinder2d2(j("st2_growing"), 1.0, grow=2.0)
    plot = j("plot.png")
    cases = [
        (["cylinder2d2", j("st2"), "--plot", plot], 0),
        (["cylinder2d2", j("st2_centred")], 1),
        (["cylinder2d2", j("st2_centred"), "--symmetry-about", "0"], 0),
        (["cylinder2d2", j("st2_low")], 1),
        (["cylinder2d2", j("st2_low"), "--cl-max-range", "0.94", "0.99",
          "--symmetry-tol", "0.04"], 0),
        (["cylinder2d2", j("st2_skew")], 1),
        (["cylinder2d2", j("st2_slow")], 1),
        (["cylinder2d2", j("st2_growing")], 1),
        (["cylinder2d2", j("missing")], 2),
        (["sedimentation", j("disk")], 0),
        (["sedimentation", j("poly16"), "--compare", j("disk"), "--plot", plot], 0),
        (["sedimentation", j("fast")], 1),
        (["sedimentation", j("fluid_basis")], 1),
        (["sedimentation", j("rf13.8")], 0),
        (["sedimentation", j("rf13.8"), "--rho-s", "1000"], 1),
        (["sedimentation", j("fast"), "--compare", j("disk")], 1),
        # 18.6 is +7.5 % off 17.3: passes at --re-tol 0.08, fails at 0.05 (above)
        (["sedimentation", j("fast"), "--re-tol", "0.08"], 0),
        # its wobble makes Re_s,max 17.385: +0.66 % from Glowinski's 17.27, the largest of
        # the three deviations (-0.20 % from Wan & Turek, +0.49 % from the mean)
        (["sedimentation", j("poly16"), "--re-tol", "0.005"], 1),
        (["sedimentation", j("poly16"), "--re-tol", "0.008"], 0),
        (["sedimentation", j("poly16"), "--compare", j("disk"), "--compare-tol", "1e-9"], 1),
        (["dkt", j("dkt_disks")], 0),
        (["dkt", j("dkt_octagons"), "--compare", j("dkt_disks"), "--plot", plot], 0),
        (["dkt", j("dkt_disks"), "--compare", j("dkt_octagons")], 1),
        (["dkt", j("dkt_late")], 1),
        (["dkt", j("dkt_disks"), "--kiss-window", "1.4", "1.6", "--tumble-window", "1.9",
          "2.1"], 0),
        (["dkt", j("dkt_disks"), "--kiss-window", "1.6", "1.8"], 1),
        (["dkt", j("dkt_disks"), "--tumble-window", "2.1", "2.5"], 1),
        (["polygons18", j("p18"), "--plot", plot], 0),
        (["polygons18", j("p18_lost")], 1),
        (["polygons18", j("p18_moving")], 1),
        (["cylinder", j("cyl"), "--plot", plot], 0),
        (["cylinder", j("cyl_bad")], 1),
        (["cylinder", j("missing")], 2),
    ]
    cases += [([kind, d] + extra, want) for kind, d, extra, want in self_test_wave(j, main)]
    bad = 0
    for argv, want in cases:
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            got = main(argv)
        ok = got == want
        bad += not ok
        print(f"{'ok  ' if ok else 'BAD '} exit {got} (want {want}): {' '.join(argv[:1])} "
              f"{' '.join(os.path.basename(a) for a in argv[1:])}")
        if not ok:
            print(out.getvalue())
    print(f"self-test: {len(cases) - bad}/{len(cases)} as expected (data in {tmp})")
    return 1 if bad else 0


# ------------------------------------------------------------------------------------------
# plumbing
# ------------------------------------------------------------------------------------------

def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"INFO  plot: wrote {path}")


def label(outdir):
    return os.path.basename(os.path.normpath(outdir))


def parse(argv):
    ap = argparse.ArgumentParser(
        description="Check a polylbm run against the paper's claims (PASS/FAIL lines).",
        epilog="See the module docstring for what each KIND checks.")
    ap.add_argument("kind", choices=sorted(DEFAULTS))
    ap.add_argument("outdir", help="the run's output directory")
    ap.add_argument("--compare", metavar="OTHERDIR",
                    help="a second run: sedimentation (the disk run), dkt (the disk run)")
    ap.add_argument("--plot", metavar="PNG", help="write the paper's figures of this kind")
    ap.add_argument("--diameter", type=float,
                    help="particle (equal-area) diameter, m; the cylinder's D (defaults per "
                         "kind: 2.5e-3, 2e-3, -, 0.1)")
    ap.add_argument("--nu", type=float, help="kinematic viscosity, m^2/s (default per kind)")
    ap.add_argument("--rho-f", type=float, help="fluid density, kg/m^3 (default per kind)")
    ap.add_argument("--rho-s", type=float,
                    help="sedimentation: particle density, kg/m^3, for Re_s (1250)")
    ap.add_argument("--t-max", type=float, default=5.0,
                    help="dkt: kissing and tumbling must happen by this time, s (5)")
    ap.add_argument("--kiss-window", type=float, nargs=2, metavar=("LO", "HI"),
                    help="dkt: the first kissing time must lie in [LO, HI] s (not checked "
                         "by default)")
    ap.add_argument("--tumble-window", type=float, nargs=2, metavar=("LO", "HI"),
                    help="dkt: the first tumbling time must lie in [LO, HI] s (not checked "
                         "by default)")
    ap.add_argument("--re-tol", type=float, default=0.05,
                    help="sedimentation: relative tolerance of Re_s,max against each "
                         "reference (0.05)")
    ap.add_argument("--compare-tol", type=float, default=0.02,
                    help="sedimentation --compare: largest |y - y_ref| as a fraction of the "
                         "reference run's drop (0.02)")
    ap.add_argument("--settle-speed", type=float, default=2e-3,
                    help="polygons18: largest |v| + |omega| r at the end, m/s (2e-3, about "
                         "1 %% of the settling speed)")
    ap.add_argument("--radius", type=float, default=1.5e-3,
                    help="polygons18: r of the rotational part of the speed, m (1.5e-3)")
    ap.add_argument("--box", type=float, nargs=2, metavar=("LX", "LY"),
                    help="polygons18: box size, m (default: from the last fields file)")
    ap.add_argument("--expect", type=int, default=18,
                    help="polygons18: number of particles (18; -1 to skip)")
    ap.add_argument("--u-mean", type=float,
                    help="cylinder, cylinder2d2: U_mean, m/s (0.2, 1.0)")
    ap.add_argument("--id", type=int, help="cylinder: particle id of the cylinder")
    ap.add_argument("--window", type=float, default=0.1,
                    help="cylinder: fraction of the run averaged at its end (0.1)")
    ap.add_argument("--cd-tol", type=float, default=0.03, help="cylinder: c_D tolerance (0.03)")
    ap.add_argument("--dp-tol", type=float, default=0.05,
                    help="cylinder: Delta p tolerance (0.05)")
    ap.add_argument("--front", type=float, nargs=2, default=[0.15, 0.2],
                    help="cylinder: front point, m")
    ap.add_argument("--back", type=float, nargs=2, default=[0.25, 0.2],
                    help="cylinder: back point, m")
    ap.add_argument("--cd-max-range", type=float, nargs=2, metavar=("LO", "HI"),
                    default=list(CD_MAX_RANGE_2D2),
                    help="cylinder2d2: allowed c_D,max (Schaefer-Turek: 3.22 3.24)")
    ap.add_argument("--cl-max-range", type=float, nargs=2, metavar=("LO", "HI"),
                    default=list(CL_MAX_RANGE_2D2),
                    help="cylinder2d2: allowed c_L,max (Schaefer-Turek: 0.99 1.01)")
    ap.add_argument("--st-range", type=float, nargs=2, metavar=("LO", "HI"),
                    default=list(ST_RANGE_2D2),
                    help="cylinder2d2: allowed St (Schaefer-Turek: 0.295 0.305)")
    ap.add_argument("--symmetry-tol", type=float, default=0.01,
                    help="cylinder2d2: largest |c_L,max + c_L,min - ABOUT| (0.01)")
    ap.add_argument("--symmetry-about", type=float, default=SYMMETRY_2D2, metavar="ABOUT",
                    help="cylinder2d2: the expected c_L,max + c_L,min (the FEATFLOW "
                         f"reference's {SYMMETRY_2D2:.4f}: the cylinder is 5 mm below the "
                         "axis; 0 for a centred one)")
    ap.add_argument("--periodic-tol", type=float, default=2e-3,
                    help="cylinder2d2: successive lift maxima agree within this (absolute, "
                         "in c_L) and successive periods within this fraction (2e-3)")
    ap.add_argument("--min-periods", type=int, default=3,
                    help="cylinder2d2: whole periodic periods required (3)")
    add_wave_args(ap)
    args = ap.parse_args(argv)
    for key, value in DEFAULTS[args.kind].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.expect is not None and args.expect < 0:
        args.expect = None
    if not 0.0 < args.window <= 1.0:
        ap.error("--window must be in (0, 1]")
    for name in ("kiss_window", "tumble_window"):
        w = getattr(args, name)
        if w is not None and not w[0] <= w[1]:
            ap.error(f"--{name.replace('_', '-')}: LO must not exceed HI")
    for name in ("cd_max_range", "cl_max_range", "st_range"):
        lo, hi = getattr(args, name)
        if not lo <= hi:
            ap.error(f"--{name.replace('_', '-')}: LO must not exceed HI")
    for name in ("re_tol", "compare_tol", "cd_tol", "dp_tol", "symmetry_tol", "periodic_tol"):
        if not getattr(args, name) > 0.0:
            ap.error(f"--{name.replace('_', '-')} must be positive")
    return args


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--self-test"]:
        return self_test()
    args = parse(argv)
    rep = Report()
    checks = {"sedimentation": check_sedimentation, "dkt": check_dkt,
              "polygons18": check_polygons18, "cylinder": check_cylinder,
              "cylinder2d2": check_cylinder2d2}
    checks.update(WAVE_CHECKS)
    try:
        checks[args.kind](args, rep)
    except DataError as e:
        print(f"ERROR {e}", file=sys.stderr)
        return 2
    if rep.failed:
        print(f"FAIL  {args.kind}: {rep.failed} check(s) failed")
    else:
        print(f"PASS  {args.kind}: all checks passed")
    return 1 if rep.failed else 0


if __name__ == "__main__":
    sys.exit(main())
