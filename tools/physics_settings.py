#!/usr/bin/env python3
"""The cost-against-error curve of physics settings (docs/science.md section 11).

For each setting (a name and physics configuration keys) and each seed, this runs with the given
`coevo` binary:

* `coevo run --preset quick` under that setting (the robots *learned* under it; `--preset`);
* `coevo fidelity --sample final --json`: every robot of the run's final population simulated
  again under the converged reference (the model, armature included, stays the run's), the
  chaos floor (the run's own setting, the robot nudged 1 µm at spawn), and for
  `--reference-error-robots` of them the reference's own error;

then, setting by setting with the rounds alternating, `coevo bench --json --no-learning-job`
for the projected cost of a paper run (`paper_run_core_hours`). It prints one Markdown table:
pooled over the seeds, the median and 90th percentile of |reference - stored| (m), the median
signed difference, Spearman's rank correlation of stored and reference fitness (pooled, and the
range over seeds), the chaos floor, the reference's own error and its chaos floor (on the
--reference-error-robots of each run), the quick runs' CPU seconds, `paper_run_core_hours`, and
whether the setting meets the criterion (median at most --max-median, Spearman at least
--min-spearman). `--rounds 0` leaves the timings out: two calls with the same --out and
disjoint settings can learn side by side, and a last call with every setting, started after
both have finished, times them on a quiet machine (a call deletes and starts again any run of
its settings without a `.done` marker, so two calls must never share a setting while one is
learning). Usage:

    python3 tools/physics_settings.py --coevo target/release/coevo --out /tmp/settings \\
        --setting a40 physics_hz=40 armature=0.002 multibody_damping=0 \\
        --setting a80 physics_hz=80 armature=0.002 multibody_damping=0 --seeds 1,2,3

(the study's model: its armature, no hidden damping; docs/science.md sections 10 and 11)

Keys are those of `[physics]` in a configuration file. The bench is a timing: compare settings
measured in one session on a quiet machine only. Everything is kept in --out (databases as
db/NAME_sSEED.sqlite, fidelity as fid/NAME_sSEED.json, timings as bench/NAME_rROUND.json) and
read back on a rerun, so an interrupted campaign goes on where it stopped; --out remembers the
binary (its SHA-256) and refuses another one.
"""

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys

# `coevo bench` flag of each physics key it can set.
BENCH_FLAGS = {
    "physics_hz": "--physics-hz",
    "solver_iterations": "--solver-iterations",
    "pgs_iterations": "--pgs-iterations",
    "collision_shapes": "--collision",
    "contact_prediction_m": "--contact-prediction-m",
    "contact_recycling": "--contact-recycling",
    "armature": "--armature",
    "multibody_damping": "--multibody-damping",
}


def parse_value(text):
    """A TOML value of a key=value pair: a number, true/false, or a string."""
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def bench_value(v):
    if isinstance(v, bool):
        return "on" if v else "off"
    return str(v)


def capture(cmd, out_path):
    """Runs `cmd`, writing its standard output to `out_path` (kept: a rerun reads it back)."""
    if os.path.exists(out_path) and os.path.getsize(out_path) > 0:
        return
    with open(out_path + ".part", "w") as out:
        subprocess.run(cmd, stdout=out, check=True)
    os.replace(out_path + ".part", out_path)


def ranks(xs):
    order = sorted(range(len(xs)), key=lambda i: xs[i])
    r = [0.0] * len(xs)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and xs[order[j + 1]] == xs[order[i]]:
            j += 1
        for k in order[i:j + 1]:
            r[k] = (i + j) / 2 + 1
        i = j + 1
    return r


def spearman(xs, ys):
    """Pearson's correlation of the average ranks (as coevo and SciPy compute it)."""
    if len(xs) < 2:
        return float("nan")
    a, b = ranks(xs), ranks(ys)
    ma, mb = statistics.fmean(a), statistics.fmean(b)
    sab = sum((x - ma) * (y - mb) for x, y in zip(a, b))
    saa = sum((x - ma) ** 2 for x in a)
    sbb = sum((y - mb) ** 2 for y in b)
    return sab / (saa * sbb) ** 0.5 if saa > 0 and sbb > 0 else float("nan")


def quantile(xs, q):
    """Type-7 quantile (NumPy's default), as coevo computes it."""
    v = sorted(xs)
    h = (len(v) - 1) * q
    lo, hi = int(h // 1), int(-(-h // 1))
    return v[lo] + (h - lo) * (v[hi] - v[lo])


def learn(a, name, keys, seed):
    """The quick run of one setting and seed, and its fidelity check."""
    db = os.path.join(a.out, "db", f"{name}_s{seed}.sqlite")
    done = db + ".done"
    toml = os.path.join(a.out, "cfg", f"{name}.toml")
    with open(toml, "w") as f:
        f.write("[physics]\n" + "".join(f"{k} = {toml_value(v)}\n" for k, v in keys.items()))
    fid = os.path.join(a.out, "fid", f"{name}_s{seed}.json")
    if not os.path.exists(done):
        # A run that did not finish is started again, and its fidelity with it.
        for stale in (db, db + "-wal", db + "-shm", fid):
            if os.path.exists(stale):
                os.remove(stale)
        subprocess.run(
            [a.coevo, "run", "--preset", a.preset, "--seed", str(seed), "--config", toml,
             "--db", db, "--threads", str(a.threads), "--quiet"],
            check=True,
        )
        open(done, "w").close()
    capture([a.coevo, "fidelity", "--db", db, "--sample", "final", "--threads",
             str(a.threads), "--reference-error-robots", str(a.reference_error_robots),
             "--json"], fid)
    status = json.loads(subprocess.run([a.coevo, "status", "--db", db, "--json"],
                                       check=True, capture_output=True, text=True).stdout)
    return json.load(open(fid)), status


def cpu_seconds(status):
    """The quick run's CPU seconds, from `coevo status --json`."""
    return status["cpu_seconds"]


def bench(a, name, keys, round_no):
    path = os.path.join(a.out, "bench", f"{name}_r{round_no}.json")
    flags = []
    for k, v in keys.items():
        if k not in BENCH_FLAGS:
            sys.exit(f"coevo bench has no flag for physics key {k}")
        flags += [BENCH_FLAGS[k], bench_value(v)]
    capture([a.coevo, "bench", "--json", "--no-learning-job", "--runs", str(a.bench_runs)]
            + flags, path)
    return json.load(open(path))["paper_run_core_hours"]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--coevo", required=True, help="the coevo binary")
    p.add_argument("--out", required=True, help="a directory for databases and JSON")
    p.add_argument("--setting", nargs="+", action="append", required=True,
                   metavar=("NAME", "KEY=VALUE"), help="a setting: its name, then [physics] keys")
    p.add_argument("--seeds", default="1,2,3", help="quick-run seeds, comma-separated")
    p.add_argument("--preset", default="quick", help="the runs' preset (smoke: a try-out)")
    p.add_argument("--threads", type=int, default=1, help="threads of each run and check")
    p.add_argument("--reference-error-robots", type=int, default=0,
                   help="robots per run also simulated twice as finely as the reference")
    p.add_argument("--bench-runs", type=int, default=3, help="timed runs per body per round")
    p.add_argument("--rounds", type=int, default=3,
                   help="bench rounds, settings alternating (0: no timings)")
    p.add_argument("--max-median", type=float, default=0.005, help="criterion: median |d| (m)")
    p.add_argument("--min-spearman", type=float, default=0.97, help="criterion: Spearman")
    a = p.parse_args()
    for sub in ("db", "cfg", "fid", "bench"):
        os.makedirs(os.path.join(a.out, sub), exist_ok=True)
    with open(a.coevo, "rb") as f:
        binary = hashlib.sha256(f.read()).hexdigest()
    manifest = os.path.join(a.out, "binary.sha256")
    if os.path.exists(manifest):
        kept = open(manifest).read().strip()
        if kept != binary:
            p.error(f"{a.out} holds the results of another coevo binary (SHA-256 {kept}); "
                    "use another --out")
    else:
        open(manifest, "w").write(binary + "\n")
    seeds = [int(s) for s in a.seeds.split(",")]
    settings = []
    for s in a.setting:
        keys = {}
        for kv in s[1:]:
            k, _, v = kv.partition("=")
            keys[k] = parse_value(v)
        settings.append((s[0], keys))

    # The learning runs and checks first (their results do not depend on the machine's load),
    # then the timings, settings alternating round by round.
    learned = {name: [learn(a, name, keys, seed) for seed in seeds] for name, keys in settings}
    hours = {name: [] for name, _ in settings}
    for round_no in range(a.rounds):
        for name, keys in settings:
            hours[name].append(bench(a, name, keys, round_no))

    print("| setting | seeds | robots | median abs. diff. (m) | 90th pct. (m) | median signed (m) | "
          "Spearman (pooled; per seed) | chaos floor median (m) | reference's own error, median "
          "(robots) | reference's chaos floor, median | quick-run CPU s | paper_run_core_hours | "
          "meets the criterion |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, keys in settings:
        robots = [r for fid, _ in learned[name] for r in fid["robots"]]
        diffs = [abs(r["difference"]) for r in robots]
        stored = [r["stored_fitness"] for r in robots]
        ref = [r["reference_fitness"] for r in robots]
        chaos = [abs(r["nudged_fitness"] - r["replayed_fitness"]) for r in robots]
        # The reference against twice its rate and iterations, and nudged 1 µm under it, on the
        # --reference-error-robots of each run.
        finer = [abs(r["finer_fitness"] - r["reference_fitness"]) for r in robots
                 if r.get("finer_fitness") is not None]
        ref_chaos = [abs(r["reference_nudged_fitness"] - r["reference_fitness"]) for r in robots
                     if r.get("reference_nudged_fitness") is not None]
        signed = statistics.median(r["difference"] for r in robots)
        fin = f"{statistics.median(finer):.4f} ({len(finer)})" if finer else "-"
        rch = f"{statistics.median(ref_chaos):.4f}" if ref_chaos else "-"
        per_seed = [fid["summary"]["spearman"] for fid, _ in learned[name]]
        per_seed = [x for x in per_seed if x is not None]
        med, p90, rho = statistics.median(diffs), quantile(diffs, 0.9), spearman(stored, ref)
        cpu = statistics.fmean(cpu_seconds(st) for _, st in learned[name])
        # --rounds 0: the learning and checks only (say, while another campaign shares the
        # machine); the timings come from a later call with the same --out.
        h = f"{statistics.median(hours[name]):.2f}" if hours[name] else "-"
        meets = "yes" if med <= a.max_median and rho >= a.min_spearman else "no"
        print(f"| {name} ({', '.join(f'{k}={v}' for k, v in keys.items())}) | {len(seeds)} | "
              f"{len(robots)} | {med:.4f} | {p90:.4f} | {signed:+.4f} | {rho:.3f}; "
              f"{min(per_seed):.2f} to {max(per_seed):.2f} | {statistics.median(chaos):.2g} | "
              f"{fin} | {rch} | {cpu:.0f} | {h} | {meets} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
