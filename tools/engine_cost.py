#!/usr/bin/env python3
"""Cost at equal accuracy: coevo (rapier3d) against MuJoCo on the evolved set (issue 27, point 5).

For every body of `coordinator/data/evolved-bodies.json` (or `--bodies N` of them), both engines
drive the same body, with the same armature, open loop with the same servo targets; for each
engine, the tool finds the coarsest step whose displacement stays within a stated tolerance of
that engine's own converged reference, and times both engines there. The ratio of the two costs
is the headline. Run it with the Python of a venv that has `mujoco` (the tool imports it; coevo
is a subprocess):

    VENV/bin/python tools/engine_cost.py --coevo target/release/coevo --out /tmp/engine_cost

Design (every choice is a flag):

* **Targets.** Per body, one open-loop pattern, the same CSV for both engines (`coevo eval
  --targets` reads it; this tool feeds MuJoCo the same rows): a CPG-like wave, hinge h's target
  at control step k (t = k / 5 Hz) is `A sin(2 pi f t + phi_h)` with A = --amplitude (0.6) x
  the joint range (pi/3, so +-0.63 rad), f = --frequency (1 Hz) and phi_h uniform in [0, 2 pi)
  from a generator seeded with "--seed:body name:h" (so a subset has the same targets as the
  whole set). Each row is held for one control period (0.2 s), as the study's controller does.
  An episode is --sim-seconds (40) s from spawn (the robot's lowest point on z = 0, no
  settling, in both engines); the displacement is the core's (coevo's link 0, MuJoCo's body
  `link0`, the one with the free joint) in the floor plane from t = 0 to the end.
* **Physics.** The study's model: armature --armature (0.002 kg m^2) on every hinge, no joint
  damping (coevo's --multibody-damping 0, passed explicitly whatever the default: science
  versions 1 to 4 kept rapier's 0.1; the tool checks that the MJCF has no
  damping on any dof and the armature asked for). MuJoCo runs the MJCF of `coevo body mjcf`
  (same boxes, masses, joints, limits, floor, kp = 1 / kd = 0.05 servos clamped to +-0.948 N m)
  with its own defaults for everything but the timestep and the integrator (Newton solver, 100
  iterations, tolerance 1e-8, pyramidal cones), set from Python.
* **References.** Each engine against its own converged reference, both with every box a
  collider: coevo at the fidelity reference of docs/science.md section 11 (480 Hz, 8 solver
  iterations of 6 PGS, --collision full, --contact-recycling off); MuJoCo at RK4 0.5 ms (the
  study's Revolve2 integrator, at half its 1 ms step). On --check-bodies (3) bodies, each
  reference is compared with its twice-finer self (coevo 960 Hz x 16 iterations, MuJoCo RK4
  0.25 ms): that is the reference's own error, the floor under which no tolerance can be asked
  for. The check bodies are spread over the hinge counts among the bodies that move (both
  references' displacement at least their median: a body that stays put checks nothing).
* **Ladders.** Rungs listed coarsest (cheapest) first. coevo (--coevo-ladder, default 40, 60,
  80, 120, 160, 240 Hz): each rung `HZ[xITERATIONS][:plate|full][:on|off]`, by default 1 solver
  iteration, --ladder-collision (plate, the study's cheap colliders) and contact recycling on,
  the rest coevo's defaults (6 PGS iterations, prediction 0.02 m); e.g. `240x8:full:off` is the
  reference at half its rate. MuJoCo (--mujoco-ladder, default 25, 20, 10, 5, 2, 1 ms): each
  rung `MS[:plate|full][:integrator]`, by default --ladder-collision and implicitfast. Every
  rate is a multiple of 5 Hz and every timestep divides the 0.2 s control period (the tool
  refuses others), so each engine applies each row at the same simulated time.
* **Error.** Per body, the endpoint error |(dx, dy)_step - (dx, dy)_ref| (m), the distance
  between where the core ends up at that step and where the engine's own reference puts it;
  also the displacement error | |d|_step - |d|_ref |, reported but not used. An invalid
  episode (coevo's `invalid`, MuJoCo non-finite or any mjWARN_BADQACC: MuJoCo resets a
  diverging simulation and only warns) has an infinite error. Summaries over the bodies: the
  median and the 90th percentile (linear interpolation; infinite if it touches an infinite
  error).
* **Tolerance.** A step meets it when the median endpoint error over the bodies is at most
  --tolerance (0.10) times the median displacement of the engine's own reference (or, with
  --tolerance-m, an absolute bound in m). Relative, so that each engine is held to the same
  share of what its robots actually do (the two engines' contact models differ, so do their
  displacements); on the median, because a 40-s open-loop gait is chaotic and a few bodies
  diverge from any reference by chance (the p90 says how many). 10 % is of the order of the
  study's fidelity criterion (median |reference - stored| <= 5 mm of fitness, tools/
  physics_settings.py) for gaits that travel a few decimetres, and well above both references'
  own error (the check above). Each engine's equal-accuracy step is the cheapest rung (by its
  measured median cost) that meets it, whatever order the ladder lists the rungs in. When an engine meets the tolerance nowhere, there is no ratio: the table of
  accuracy-matched costs still compares the engines, each rung of one against the cheapest
  rung of the other that is at least as accurate (from the ladders' single timings).
* **Cost.** CPU seconds of one episode per body: coevo's own `cpu_seconds` (thread CPU time of
  the simulation alone), MuJoCo's `time.process_time()` around the stepping loop only (one
  `mj_step(model, data, nstep)` per control step, no rendering, single-threaded). Every stage
  runs body by body with the engines interleaved (coevo body 1, MuJoCo body 1, coevo body 2,
  ...) so drifts of a shared machine's load hit both alike; at each engine's chosen step the
  bodies are timed --timing-repeats (3) more times, interleaved likewise, and the cost of a
  body is the median of its timings. Reported: the median per body and the total over the set
  (the headline ratio is coevo's total over MuJoCo's), with the load average before and after.

Everything lands in --out: the bodies' trees, targets and MJCF, and one JSON per engine,
setting and body (`coevo/SETTING/BODY.json`, `mujoco/SETTING/BODY.json`; timings as
`.../BODY.tN.json`), read back on a rerun, so a rerun costs nothing and an interrupted one goes
on where it stopped; --out remembers the parameters, the coevo binary (SHA-256) and the MuJoCo
version, and refuses others. It prints one Markdown table (per engine and step: the median and
p90 endpoint and displacement errors, absolute and relative to the median reference
displacement, invalid runs, the median and total cost), the reference checks, and a last line
with the equal-accuracy ratio; --json FILE writes every figure. Run one process at a time: the
timings are CPU times, but a busy machine still slows both engines (caches, frequency).

The run of issue 27 (MuJoCo 4.2.0; about 30 CPU minutes, all of it cached in --out):

    VENV/bin/python tools/engine_cost.py --coevo target/release/coevo --out /tmp/engine_cost \
        --timing-repeats 1 --json /tmp/engine_cost.json \
        --coevo-ladder 40,60,80,120,160,40x8,60x8,240:plate:off,240,240:full,120x8,120x8:full:off,240x4,240x8:full:off \
        --mujoco-ladder 25,20,10,5,5:full,2,2:full,1,1:full
"""

import argparse
import hashlib
import json
import math
import os
import random
import subprocess
import sys
import time

CONTROL_HZ = 5
JOINT_RANGE = math.pi / 3
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---------------------------------------------------------------------------------------------
# Bodies and targets


def select(bodies, n):
    """`n` bodies spread evenly over the set (which is sorted by hinge count), all if n is 0."""
    if not n or n >= len(bodies):
        return list(bodies)
    if n == 1:
        return [bodies[len(bodies) // 2]]
    idx = sorted({round(i * (len(bodies) - 1) / (n - 1)) for i in range(n)})
    return [bodies[i] for i in idx]


def targets_rows(name, hinges, a):
    """The open-loop targets of body `name`: one row (t, target per hinge) per control step."""
    phases = [random.Random(f"{a.seed}:{name}:{h}").uniform(0.0, 2.0 * math.pi) for h in range(hinges)]
    amp = a.amplitude * JOINT_RANGE
    rows = []
    for k in range(round(a.sim_seconds * CONTROL_HZ)):
        t = k / CONTROL_HZ
        rows.append([t] + [amp * math.sin(2.0 * math.pi * a.frequency * t + p) for p in phases])
    return rows


def write_targets(path, rows, hinges, a):
    with open(path, "w") as f:
        f.write(
            f"# engine_cost.py: A = {a.amplitude} x range, f = {a.frequency} Hz, seed {a.seed}\n"
        )
        f.write(",".join(["t"] + [f"hinge{h}" for h in range(hinges)]) + "\n")
        for r in rows:
            f.write(",".join(repr(v) for v in r) + "\n")


# ---------------------------------------------------------------------------------------------
# Engines


def coevo_name(hz, iters, collision, recycling):
    return f"hz{hz}_it{iters}_{collision}" + ("" if recycling else "_norecycle")


def run_coevo(a, tree, targets, hz, iters, collision, recycling):
    cmd = [
        a.coevo, "eval", "--tree", tree, "--targets", targets, "--json",
        "--physics-hz", str(hz), "--solver-iterations", str(iters),
        "--collision", collision, "--contact-recycling", "on" if recycling else "off",
        "--armature", str(a.armature), "--multibody-damping", "0",
        "--sim-seconds", str(a.sim_seconds),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"engine_cost: {' '.join(cmd)} failed: {out.stderr.strip()}")
    r = json.loads(out.stdout)
    return {
        "delta": r["delta"],
        "displacement": r["displacement"],
        "cpu_seconds": r["cpu_seconds"],
        "steps": r["steps"],
        "invalid": bool(r["invalid"]),
        "sanity": r.get("sanity"),
        "load1": os.getloadavg()[0],
    }


def parse_coevo_rung(text, a):
    """HZ[xITERATIONS][:plate|full][:on|off] -> (hz, iterations, collision, recycling)."""
    parts = text.strip().split(":")
    hz, _, it = parts[0].partition("x")
    collision = parts[1] if len(parts) > 1 else a.ladder_collision
    recycling = (parts[2] if len(parts) > 2 else "on") == "on"
    if collision not in ("plate", "full") or len(parts) > 3:
        sys.exit(f"engine_cost: bad coevo rung {text!r}")
    return (int(hz), int(it) if it else 1, collision, recycling)


def parse_mujoco_rung(text, a):
    """MS[:plate|full][:integrator] -> (integrator, ms, collision)."""
    parts = text.strip().split(":")
    collision = parts[1] if len(parts) > 1 else a.ladder_collision
    integrator = parts[2] if len(parts) > 2 else "implicitfast"
    if collision not in ("plate", "full") or integrator not in ("implicitfast", "implicit", "rk4", "euler"):
        sys.exit(f"engine_cost: bad MuJoCo rung {text!r}")
    return (integrator, float(parts[0]), collision)


def mujoco_name(integrator, ms, collision):
    return f"{integrator}_{ms:g}ms_{collision}"


_MODELS = {}


def mujoco_model(a, xml_path):
    import mujoco

    if xml_path not in _MODELS:
        m = mujoco.MjModel.from_xml_path(xml_path)
        hinge = mujoco.mjtJoint.mjJNT_HINGE
        for j in range(m.njnt):
            d = m.jnt_dofadr[j]
            if m.jnt_type[j] == hinge and abs(m.dof_armature[d] - a.armature) > 1e-12:
                sys.exit(f"engine_cost: {xml_path} joint {j} has armature {m.dof_armature[d]}")
        if any(v != 0.0 for v in m.dof_damping):
            sys.exit(f"engine_cost: {xml_path} has joint damping {list(m.dof_damping)}")
        _MODELS[xml_path] = m
    return _MODELS[xml_path]


def run_mujoco(a, xml_path, rows, integrator, ms):
    import mujoco

    m = mujoco_model(a, xml_path)
    m.opt.timestep = ms / 1000.0
    m.opt.integrator = {
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
    }[integrator]
    per_control = round(1.0 / CONTROL_HZ / m.opt.timestep)
    actuators = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo{h}") for h in range(m.nu)]
    if min(actuators, default=0) < 0 or len(rows[0]) - 1 != m.nu:
        sys.exit(f"engine_cost: {xml_path}: actuators servo0.. do not match the targets")
    core = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "link0")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    start = (float(d.xpos[core][0]), float(d.xpos[core][1]))
    t0 = time.process_time()
    for row in rows:
        for k, v in zip(actuators, row[1:]):
            d.ctrl[k] = v
        mujoco.mj_step(m, d, nstep=per_control)
    cpu = time.process_time() - t0
    end = (float(d.xpos[core][0]), float(d.xpos[core][1]))
    finite = all(math.isfinite(v) for v in d.qpos)
    warnings = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
    dx, dy = end[0] - start[0], end[1] - start[1]
    return {
        "delta": [dx, dy],
        "displacement": math.hypot(dx, dy),
        "cpu_seconds": cpu,
        "steps": per_control * len(rows),
        "invalid": (not finite) or warnings > 0,
        "badqacc_warnings": warnings,
        "final_z": float(d.xpos[core][2]),
        "load1": os.getloadavg()[0],
    }


# ---------------------------------------------------------------------------------------------
# Cache and stages


def cached(path, compute):
    if os.path.exists(path):
        with open(path) as f:
            return json.load(f)
    r = compute()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(r, f)
    os.replace(tmp, path)
    return r


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def stage(a, bodies, coevo_setting, mujoco_setting, repeat=0, log=None):
    """Runs (or reads back) one coevo setting and one MuJoCo setting on every body, interleaved.
    A setting is None to skip that engine. Returns ({body: coevo result}, {body: MuJoCo result})."""
    res_c, res_m = {}, {}
    suffix = f".t{repeat}" if repeat else ""
    for b in bodies:
        if coevo_setting:
            hz, iters, collision, recycling = coevo_setting
            name = coevo_name(hz, iters, collision, recycling)
            path = os.path.join(a.out, "coevo", name, b["name"] + suffix + ".json")
            fresh = not os.path.exists(path)
            res_c[b["name"]] = cached(
                path, lambda: run_coevo(a, b["tree_path"], b["targets_path"], hz, iters, collision, recycling)
            )
            if fresh and log:
                log(f"coevo {name} {b['name']}{suffix}: {res_c[b['name']]['cpu_seconds']:.3f} s")
        if mujoco_setting:
            integrator, ms, collision = mujoco_setting
            name = mujoco_name(integrator, ms, collision)
            path = os.path.join(a.out, "mujoco", name, b["name"] + suffix + ".json")
            fresh = not os.path.exists(path)
            res_m[b["name"]] = cached(
                path, lambda: run_mujoco(a, b["mjcf"][collision], b["rows"], integrator, ms)
            )
            if fresh and log:
                log(f"mujoco {name} {b['name']}{suffix}: {res_m[b['name']]['cpu_seconds']:.3f} s")
    return res_c, res_m


# ---------------------------------------------------------------------------------------------
# Statistics


def quantile(values, q):
    v = sorted(values)
    if not v:
        return float("nan")
    x = q * (len(v) - 1)
    lo, hi = math.floor(x), math.ceil(x)
    if math.isinf(v[lo]) or math.isinf(v[hi]):
        return float("inf")
    return v[lo] + (v[hi] - v[lo]) * (x - lo)


def median(values):
    return quantile(values, 0.5)


def errors(results, reference):
    """Per body: endpoint and displacement errors of `results` against `reference`."""
    out = {}
    for name, r in results.items():
        ref = reference[name]
        if r["invalid"] or ref["invalid"]:
            out[name] = (float("inf"), float("inf"))
            continue
        end = math.hypot(r["delta"][0] - ref["delta"][0], r["delta"][1] - ref["delta"][1])
        out[name] = (end, abs(r["displacement"] - ref["displacement"]))
    return out


def summary(results, reference, ref_median):
    e = errors(results, reference)
    end = [v[0] for v in e.values()]
    disp = [v[1] for v in e.values()]
    cpu = [r["cpu_seconds"] for r in results.values()]
    return {
        "endpoint_median_m": median(end),
        "endpoint_p90_m": quantile(end, 0.9),
        "endpoint_median_rel": median(end) / ref_median,
        "endpoint_p90_rel": quantile(end, 0.9) / ref_median,
        "displacement_median_m": median(disp),
        "displacement_p90_m": quantile(disp, 0.9),
        "invalid": sum(1 for r in results.values() if r["invalid"]),
        "cpu_median_s": median(cpu),
        "cpu_total_s": sum(cpu),
        "per_body": {
            n: {"endpoint_m": e[n][0], "displacement_error_m": e[n][1],
                "displacement_m": results[n]["displacement"], "cpu_seconds": results[n]["cpu_seconds"],
                "invalid": results[n]["invalid"]}
            for n in results
        },
    }


def fmt(x, digits=3):
    if x is None:
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.{digits}f}"


def jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    return x


# ---------------------------------------------------------------------------------------------


def main():
    p = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[1:]),
    )
    p.add_argument("--coevo", required=True, help="the coevo binary")
    p.add_argument("--out", required=True, help="cache directory (created; reused on a rerun)")
    p.add_argument("--bodies-file", default=os.path.join(REPO, "coordinator/data/evolved-bodies.json"))
    p.add_argument("--bodies", type=int, default=0, help="use N bodies spread over the set (0: all)")
    p.add_argument("--sim-seconds", type=float, default=40.0)
    p.add_argument("--seed", type=int, default=27)
    p.add_argument("--amplitude", type=float, default=0.6, help="target amplitude, x the joint range")
    p.add_argument("--frequency", type=float, default=1.0, help="target frequency (Hz)")
    p.add_argument("--armature", type=float, default=0.002, help="kg m^2 per hinge, both engines")
    p.add_argument("--ladder-collision", choices=["plate", "full"], default="plate")
    p.add_argument("--coevo-ladder", default="40,60,80,120,160,240",
                   help="coevo rungs, coarsest first: HZ[xITERATIONS][:plate|full][:on|off] "
                        "(default 1 iteration, --ladder-collision, recycling on)")
    p.add_argument("--mujoco-ladder", default="25,20,10,5,2,1",
                   help="MuJoCo rungs, coarsest first: MS[:plate|full][:implicitfast|implicit|rk4|euler] "
                        "(default --ladder-collision, implicitfast)")
    p.add_argument("--mujoco-reference-ms", type=float, default=0.5, help="MuJoCo RK4 reference (ms)")
    p.add_argument("--check-bodies", type=int, default=3, help="bodies for the 2x-finer reference check")
    p.add_argument("--tolerance", type=float, default=0.10,
                   help="median endpoint error at most this x the median reference displacement")
    p.add_argument("--tolerance-m", type=float, default=None, help="an absolute tolerance (m) instead")
    p.add_argument("--timing-repeats", type=int, default=3, help="extra timings at the chosen steps")
    p.add_argument("--json", default=None, help="write every figure to this JSON file ('-': stdout)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    a = p.parse_args()

    import mujoco

    a.coevo = os.path.abspath(a.coevo)
    coevo_rungs = [parse_coevo_rung(x, a) for x in a.coevo_ladder.split(",")]
    mujoco_rungs = [parse_mujoco_rung(x, a) for x in a.mujoco_ladder.split(",")]
    for hz in [r[0] for r in coevo_rungs] + [480, 960]:
        if hz % CONTROL_HZ:
            sys.exit(f"engine_cost: {hz} Hz is not a multiple of the {CONTROL_HZ} Hz control rate")
    for ms in [r[1] for r in mujoco_rungs] + [a.mujoco_reference_ms, a.mujoco_reference_ms / 2]:
        n = 1000.0 / CONTROL_HZ / ms
        if abs(n - round(n)) > 1e-9:
            sys.exit(f"engine_cost: {ms} ms does not divide the {1000 // CONTROL_HZ} ms control period")
    if abs(a.sim_seconds * CONTROL_HZ - round(a.sim_seconds * CONTROL_HZ)) > 1e-9:
        sys.exit("engine_cost: --sim-seconds must be a whole number of control periods")

    log = None if a.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    os.makedirs(a.out, exist_ok=True)
    meta = {
        "coevo_sha256": sha256(a.coevo),
        "mujoco_version": mujoco.__version__,
        "sim_seconds": a.sim_seconds,
        "seed": a.seed,
        "amplitude": a.amplitude,
        "frequency": a.frequency,
        "armature": a.armature,
        "bodies_file_sha256": sha256(a.bodies_file),
    }
    meta_path = os.path.join(a.out, "meta.json")
    if os.path.exists(meta_path):
        with open(meta_path) as f:
            old = json.load(f)
        if old != meta:
            diff = {k: (old.get(k), meta[k]) for k in meta if old.get(k) != meta[k]}
            sys.exit(f"engine_cost: {a.out} was made with other parameters (old, new): {diff}")
    else:
        with open(meta_path, "w") as f:
            json.dump(meta, f, indent=1)

    with open(a.bodies_file) as f:
        all_bodies = json.load(f)["bodies"]
    all_bodies = sorted(all_bodies, key=lambda b: b["hinges"])  # stable: the file's order within
    bodies = select(all_bodies, a.bodies)
    for d in ("trees", "targets", "mjcf"):
        os.makedirs(os.path.join(a.out, d), exist_ok=True)
    for b in bodies:
        b["tree_path"] = os.path.join(a.out, "trees", b["name"] + ".json")
        with open(b["tree_path"], "w") as f:
            json.dump(b["tree"], f)
        b["rows"] = targets_rows(b["name"], b["hinges"], a)
        b["targets_path"] = os.path.join(a.out, "targets", b["name"] + ".csv")
        write_targets(b["targets_path"], b["rows"], b["hinges"], a)
        b["mjcf"] = {}
        for collision in ("full", "plate"):
            path = os.path.join(a.out, "mjcf", f"{b['name']}_{collision}.xml")
            if not os.path.exists(path):
                out = subprocess.run(
                    [a.coevo, "body", "mjcf", b["tree_path"], "--collision", collision,
                     "--armature", str(a.armature)], capture_output=True, text=True)
                if out.returncode != 0:
                    sys.exit(f"engine_cost: coevo body mjcf failed: {out.stderr.strip()}")
                with open(path, "w") as f:
                    f.write(out.stdout)
            b["mjcf"][collision] = path

    load_before = os.getloadavg()
    t_start = time.time()

    # References, then each reference's 2x-finer check on a few bodies.
    coevo_ref = (480, 8, "full", False)
    mujoco_ref = ("rk4", a.mujoco_reference_ms, "full")
    ref_c, ref_m = stage(a, bodies, coevo_ref, mujoco_ref, log=log)
    ref_median = {
        "coevo": median([r["displacement"] for r in ref_c.values()]),
        "mujoco": median([r["displacement"] for r in ref_m.values()]),
    }
    # Check bodies that move (a body that stays put checks nothing): those whose displacement is
    # at least the median in both references, spread over the hinge counts.
    moving = [b for b in bodies if ref_c[b["name"]]["displacement"] >= ref_median["coevo"]
              and ref_m[b["name"]]["displacement"] >= ref_median["mujoco"]] or bodies
    check = select(moving, a.check_bodies) if a.check_bodies else []
    fine_c, fine_m = stage(a, check, (960, 16, "full", False), ("rk4", a.mujoco_reference_ms / 2, "full"), log=log)
    checks = {
        "coevo": {
            "setting": coevo_name(960, 16, "full", False),
            "per_body": {n: {"endpoint_m": e[0], "displacement_error_m": e[1],
                             "reference_displacement_m": ref_c[n]["displacement"],
                             "reference_cpu_s": ref_c[n]["cpu_seconds"],
                             "finer_cpu_s": fine_c[n]["cpu_seconds"]}
                         for n, e in errors(fine_c, ref_c).items()},
        },
        "mujoco": {
            "setting": mujoco_name("rk4", a.mujoco_reference_ms / 2, "full"),
            "per_body": {n: {"endpoint_m": e[0], "displacement_error_m": e[1],
                             "reference_displacement_m": ref_m[n]["displacement"],
                             "reference_cpu_s": ref_m[n]["cpu_seconds"],
                             "finer_cpu_s": fine_m[n]["cpu_seconds"]}
                         for n, e in errors(fine_m, ref_m).items()},
        },
    }

    # The ladders, rung by rung, coarsest first, the engines interleaved.
    ladder = {"coevo": [], "mujoco": []}
    runs = {"coevo": {}, "mujoco": {}}
    for i in range(max(len(coevo_rungs), len(mujoco_rungs))):
        cs = coevo_rungs[i] if i < len(coevo_rungs) else None
        ms = mujoco_rungs[i] if i < len(mujoco_rungs) else None
        rc, rm = stage(a, bodies, cs, ms, log=log)
        if cs:
            runs["coevo"][cs] = rc
            s = summary(rc, ref_c, ref_median["coevo"])
            s.update(setting=coevo_name(*cs), step_s=1.0 / cs[0],
                     label=f"{cs[0]} Hz, {cs[1]} it, {cs[2]}" + ("" if cs[3] else ", recycling off"))
            ladder["coevo"].append(s)
        if ms:
            runs["mujoco"][ms] = rm
            s = summary(rm, ref_m, ref_median["mujoco"])
            s.update(setting=mujoco_name(*ms), step_s=ms[1] / 1000.0, label=f"{ms[0]} {ms[1]:g} ms, {ms[2]}")
            ladder["mujoco"].append(s)
    def bound(engine):
        return a.tolerance_m if a.tolerance_m is not None else a.tolerance * ref_median[engine]

    # The cheapest rung meeting the tolerance (by its measured median cost, so the choice does
    # not depend on the order the ladder is given in).
    chosen = {}
    for engine in ("coevo", "mujoco"):
        rungs = ladder[engine]
        for r in rungs:
            r["meets"] = r["endpoint_median_m"] <= bound(engine)
        meeting = [i for i, r in enumerate(rungs) if r["meets"]]
        chosen[engine] = min(meeting, key=lambda i: rungs[i]["cpu_median_s"]) if meeting else None

    # Extra timings at the chosen steps, interleaved.
    cs = coevo_rungs[chosen["coevo"]] if chosen["coevo"] is not None else None
    ms = mujoco_rungs[chosen["mujoco"]] if chosen["mujoco"] is not None else None
    timings = {"coevo": {b["name"]: [] for b in bodies}, "mujoco": {b["name"]: [] for b in bodies}}
    for b in bodies:
        if cs:
            timings["coevo"][b["name"]].append(runs["coevo"][cs][b["name"]]["cpu_seconds"])
        if ms:
            timings["mujoco"][b["name"]].append(runs["mujoco"][ms][b["name"]]["cpu_seconds"])
    for t in range(1, a.timing_repeats + 1):
        rc, rm = stage(a, bodies, cs, ms, repeat=t, log=log)
        for n, r in rc.items():
            timings["coevo"][n].append(r["cpu_seconds"])
        for n, r in rm.items():
            timings["mujoco"][n].append(r["cpu_seconds"])
    cost = {}
    for engine, setting in (("coevo", cs), ("mujoco", ms)):
        if setting is None:
            cost[engine] = None
            continue
        per_body = {n: median(v) for n, v in timings[engine].items()}
        rung = ladder[engine][chosen[engine]]
        cost[engine] = {
            "setting": rung["setting"],
            "label": rung["label"],
            "per_body_s": per_body,
            "timings_s": timings[engine],
            "median_s": median(list(per_body.values())),
            "total_s": sum(per_body.values()),
        }
    ratio = None
    if cost["coevo"] and cost["mujoco"]:
        ratio = {
            "total": cost["coevo"]["total_s"] / cost["mujoco"]["total_s"],
            "median": cost["coevo"]["median_s"] / cost["mujoco"]["median_s"],
            "per_body_median": median(
                [cost["coevo"]["per_body_s"][n] / cost["mujoco"]["per_body_s"][n] for n in cost["coevo"]["per_body_s"]]
            ),
        }
    # Accuracy-matched costs, from the ladders' own (single) timings: for each rung of one
    # engine, the cheapest rung of the other that is at least as accurate (median endpoint
    # error relative to its own median reference displacement, or in m with --tolerance-m).
    def err(r):
        return r["endpoint_median_m"] if a.tolerance_m is not None else r["endpoint_median_rel"]

    matched = {}
    for engine, other in (("coevo", "mujoco"), ("mujoco", "coevo")):
        rows = []
        for r in ladder[engine]:
            ok = [o for o in ladder[other] if err(o) <= err(r)]
            best = min(ok, key=lambda o: o["cpu_total_s"]) if ok else None
            rows.append({
                "rung": r["label"], "error": err(r), "cpu_total_s": r["cpu_total_s"],
                "match": best["label"] if best else None, "match_error": err(best) if best else None,
                "match_cpu_total_s": best["cpu_total_s"] if best else None,
                "coevo_over_mujoco": (None if best is None else
                                      (r["cpu_total_s"] / best["cpu_total_s"] if engine == "coevo"
                                       else best["cpu_total_s"] / r["cpu_total_s"])),
            })
        matched[engine] = rows
    load_after = os.getloadavg()

    # ---- Report
    recorded = [r["load1"] for e in runs.values() for rr in e.values() for r in rr.values() if "load1" in r]
    load_text = (f"; when the runs were timed: median {median(recorded):.2f}, {min(recorded):.2f} to "
                 f"{max(recorded):.2f}" if recorded else "")
    tol_text = (f"{a.tolerance_m} m" if a.tolerance_m is not None
                else f"{a.tolerance:.0%} of the engine's median reference displacement")
    print(f"## Cost at equal accuracy: coevo against MuJoCo {mujoco.__version__}\n")
    print(f"{len(bodies)} bodies of {os.path.relpath(a.bodies_file, REPO)}, {a.sim_seconds:g}-s open-loop "
          f"episodes (A = {a.amplitude} x range, f = {a.frequency:g} Hz, seed {a.seed}), armature "
          f"{a.armature} kg m^2. Tolerance: median endpoint error <= {tol_text}. "
          f"Load average (1 min) of this invocation {load_before[0]:.2f} before, {load_after[0]:.2f} after "
          f"({os.cpu_count()} CPUs){load_text}.\n")
    print("| engine | setting | median endpoint err (m) | p90 (m) | median rel | p90 rel | "
          "median \\|d\\| err (m) | invalid | median CPU s | total CPU s | meets |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    refs = {"coevo": (coevo_name(*coevo_ref), ref_c), "mujoco": (mujoco_name(*mujoco_ref), ref_m)}
    for engine in ("coevo", "mujoco"):
        name, rr = refs[engine]
        cpu = [r["cpu_seconds"] for r in rr.values()]
        print(f"| {engine} | reference {name} (median d = {ref_median[engine]:.3f} m) | 0 | 0 | 0 | 0 | 0 | "
              f"{sum(1 for r in rr.values() if r['invalid'])} | {fmt(median(cpu))} | {fmt(sum(cpu), 1)} | |")
        for i, r in enumerate(ladder[engine]):
            mark = "yes" if r["meets"] else "no"
            if chosen[engine] == i:
                mark = "**chosen**"
            print(f"| {engine} | {r['label']} | {fmt(r['endpoint_median_m'])} | {fmt(r['endpoint_p90_m'])} | "
                  f"{fmt(r['endpoint_median_rel'], 2)} | {fmt(r['endpoint_p90_rel'], 2)} | "
                  f"{fmt(r['displacement_median_m'])} | {r['invalid']} | {fmt(r['cpu_median_s'], 4)} | "
                  f"{fmt(r['cpu_total_s'], 2)} | {mark} |")
    print("\nReference checks (reference against its 2x-finer self; endpoint error, m):\n")
    print("| engine | finer setting | body | reference d (m) | endpoint err (m) | \\|d\\| err (m) | ref CPU s | finer CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    for engine in ("coevo", "mujoco"):
        c = checks[engine]
        for n, v in c["per_body"].items():
            print(f"| {engine} | {c['setting']} | {n} | {fmt(v['reference_displacement_m'])} | {fmt(v['endpoint_m'])} | "
                  f"{fmt(v['displacement_error_m'])} | {fmt(v['reference_cpu_s'], 2)} | {fmt(v['finer_cpu_s'], 2)} |")
    unit = "m" if a.tolerance_m is not None else "rel"
    print("\nAccuracy-matched costs (ladder timings; each rung against the cheapest rung of the other "
          f"engine whose median endpoint error ({unit}) is no larger):\n")
    print(f"| rung | error ({unit}) | total CPU s | other engine's match | its error | its total CPU s | coevo / MuJoCo |")
    print("|---|---|---|---|---|---|---|")
    for engine in ("coevo", "mujoco"):
        for r in matched[engine]:
            print(f"| {engine} {r['rung']} | {fmt(r['error'], 3)} | {fmt(r['cpu_total_s'], 2)} | {r['match'] or 'none'} | "
                  f"{fmt(r['match_error'], 3)} | {fmt(r['match_cpu_total_s'], 2)} | {fmt(r['coevo_over_mujoco'], 2)} |")
    print()
    for engine in ("coevo", "mujoco"):
        c = cost[engine]
        if c is None:
            print(f"{engine}: no step of the ladder meets the tolerance")
        else:
            print(f"{engine}: cheapest step within tolerance {c['label']}: {fmt(c['median_s'], 4)} CPU s per "
                  f"episode (median over bodies), {fmt(c['total_s'], 3)} CPU s for the set "
                  f"({1 + a.timing_repeats} timings per body, median)")
    if ratio:
        print(f"\n**Equal-accuracy cost ratio coevo / MuJoCo: {ratio['total']:.3g} (total over the set; "
              f"median per body {ratio['median']:.3g}, median of per-body ratios {ratio['per_body_median']:.3g})**")
    else:
        print("\n**Equal-accuracy cost ratio: undefined (an engine meets the tolerance at no step)**")

    if a.json:
        doc = {
            "meta": meta,
            "bodies": [b["name"] for b in bodies],
            "tolerance": {"relative": a.tolerance, "absolute_m": a.tolerance_m,
                          "bound_m": {e: bound(e) for e in ("coevo", "mujoco")}},
            "reference": {e: {"setting": refs[e][0], "median_displacement_m": ref_median[e],
                              "per_body": refs[e][1]} for e in ("coevo", "mujoco")},
            "reference_checks": checks,
            "ladder": ladder,
            "chosen": {e: (ladder[e][chosen[e]]["setting"] if chosen[e] is not None else None)
                       for e in ("coevo", "mujoco")},
            "cost": cost,
            "ratio": ratio,
            "accuracy_matched": matched,
            "load_average": {"before": load_before, "after": load_after},
            "wall_seconds_this_run": time.time() - t_start,
        }
        text = json.dumps(jsonable(doc), indent=1)
        if a.json == "-":
            print(text)
        else:
            with open(a.json, "w") as f:
                f.write(text + "\n")


if __name__ == "__main__":
    main()
