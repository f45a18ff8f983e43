#!/usr/bin/env python3
"""What a coarser physics setting buys and what it costs (docs/science.md section 10).

For each setting (physics rate in Hz and speculative contact distance in m) this runs, with the
given `coevo` binary:

* `coevo bench --json --no-learning-job`: the evolved set's projected cost of a paper run
  (`paper_run_core_hours`), its median body's real-time factor, and the worst sanity figures
  over every benchmark body (the bounds of docs/science.md section 10: penetration < 5 mm, joint
  gap < 1 mm, speed < 3 m/s, range excess < 0.05 rad), as the median of `--rounds` timings with
  the settings alternating;
* per seed, `coevo run --preset quick` under that setting, then `coevo fidelity --top 40`: the
  learned robots re-simulated under the fine reference (240 Hz, 4 solver iterations, every box a
  collider): the median ratio of fine to stored fitness and how many robots are within 10%.

and prints one Markdown table. Usage:

    python3 tools/physics_settings.py --coevo target/release/coevo --out /tmp/settings \
        --settings 45:0.02,30:0.03 --seeds 1,2

The bench is a timing: run it on a quiet machine, and compare settings measured in one
session only; where the machine's speed varies, count instructions instead (`valgrind
--tool=callgrind` on the same `coevo bench` command), as docs/science.md section 10 does.
Databases and JSON are kept in --out and read back on a rerun, so an interrupted campaign
goes on where it stopped; --out remembers the binary (its SHA-256) and refuses another one.
"""

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys


def run(cmd, out_path):
    """Runs `cmd`, writing its standard output to `out_path` (kept: a rerun reads it back)."""
    if os.path.exists(out_path) and os.path.getsize(out_path) > 0:
        return
    with open(out_path + ".part", "w") as out:
        subprocess.run(cmd, stdout=out, check=True)
    os.replace(out_path + ".part", out_path)


def tag(hz, prediction):
    """The part of a file name that says the setting."""
    return f"hz{hz}_pred{prediction}"


def fidelity(coevo, out, hz, prediction, seeds):
    """The quick runs and their fidelity check: fine / stored fitness of the learned robots."""
    setting = tag(hz, prediction)
    ratios, within, robots = [], 0, 0
    toml = os.path.join(out, f"{setting}.toml")
    with open(toml, "w") as f:
        f.write(f"[physics]\nphysics_hz = {hz}\ncontact_prediction_m = {prediction}\n")
    for seed in seeds:
        db = os.path.join(out, f"quick_{setting}_seed{seed}.sqlite")
        done = os.path.join(out, f"quick_{setting}_seed{seed}.done")
        fid_path = os.path.join(out, f"fidelity_{setting}_seed{seed}.json")
        if not os.path.exists(done):
            # A run that did not finish is started again, and its fidelity with it.
            for stale in (db, db + "-wal", db + "-shm", fid_path):
                if os.path.exists(stale):
                    os.remove(stale)
            subprocess.run(
                [coevo, "run", "--preset", "quick", "--seed", str(seed), "--config", toml,
                 "--db", db, "--quiet"],
                check=True,
            )
            open(done, "w").close()
        run([coevo, "fidelity", "--db", db, "--top", "40", "--json"], fid_path)
        for r in json.load(open(fid_path))["robots"]:
            stored, fine = r["stored_fitness"], r["fine_fitness"]
            if stored > 0:
                ratios.append(fine / stored)
            within += abs(fine - stored) <= 0.1 * abs(stored)
            robots += 1
    return {"ratios": ratios, "within": within, "robots": robots}


def bench(coevo, out, hz, prediction, bench_runs, round_no):
    """One timing of the evolved set and the benchmark robots, with their sanity figures."""
    bench_path = os.path.join(
        out, f"bench_{tag(hz, prediction)}_runs{bench_runs}_round{round_no}.json"
    )
    run(
        [coevo, "bench", "--json", "--no-learning-job", "--runs", str(bench_runs),
         "--physics-hz", str(hz), "--contact-prediction-m", str(prediction)],
        bench_path,
    )
    b = json.load(open(bench_path))
    bodies = b["evolved"]["bodies"] + b["bodies"]
    worst = {k: max(x["sanity"][k] for x in bodies) for k in bodies[0]["sanity"]}
    return {
        "core_hours": b["paper_run_core_hours"],
        "median_rt": b["evolved"]["realtime_factor_median"],
        "penetration_mm": worst["max_penetration_m"] * 1e3,
        "gap_um": worst["max_joint_gap_m"] * 1e6,
        "speed": worst["max_body_speed_mps"],
        "range": worst["max_range_excess_rad"],
        "invalid": sum(x["invalid"] for x in bodies),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--coevo", required=True, help="the coevo binary")
    p.add_argument("--out", required=True, help="a directory for databases and JSON")
    p.add_argument("--settings", default="45:0.02,30:0.03", help="HZ:PREDICTION,...")
    p.add_argument("--seeds", default="1", help="quick-run seeds, comma-separated")
    p.add_argument("--bench-runs", type=int, default=3, help="timed runs per body per round")
    p.add_argument("--rounds", type=int, default=3, help="bench rounds, settings alternating")
    a = p.parse_args()
    if a.rounds < 1 or a.bench_runs < 1:
        p.error("--rounds and --bench-runs must be at least 1")
    os.makedirs(a.out, exist_ok=True)
    with open(a.coevo, "rb") as f:
        binary = hashlib.sha256(f.read()).hexdigest()
    manifest = os.path.join(a.out, "binary.sha256")
    if os.path.exists(manifest):
        with open(manifest) as f:
            kept = f.read().strip()
        if kept != binary:
            p.error(f"{a.out} holds the results of another coevo binary (SHA-256 {kept}); "
                    "use another --out")
    else:
        with open(manifest, "w") as f:
            f.write(binary + "\n")
    seeds = [int(s) for s in a.seeds.split(",")]
    settings = [(int(h), float(q)) for h, q in (x.split(":") for x in a.settings.split(","))]
    # The learning runs first (their results do not depend on the machine's load), then the
    # timings, settings alternating round by round so that a drift in the machine's speed
    # touches all of them alike; each figure is the median over the rounds.
    fid = [fidelity(a.coevo, a.out, h, q, seeds) for h, q in settings]
    timings = [[] for _ in settings]
    for round_no in range(a.rounds):
        for i, (h, q) in enumerate(settings):
            timings[i].append(bench(a.coevo, a.out, h, q, a.bench_runs, round_no))
    base = statistics.median(t["core_hours"] for t in timings[0])
    print("| physics_hz | contact_prediction_m | paper_run_core_hours | vs first | median body "
          "| worst penetration | joint gap | speed | range excess | invalid | fine / stored "
          "(median) | within 10% |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (h, q), f, ts in zip(settings, fid, timings):
        hours = statistics.median(t["core_hours"] for t in ts)
        rt = statistics.median(t["median_rt"] for t in ts)
        w = {k: max(t[k] for t in ts) for k in ("penetration_mm", "gap_um", "speed", "range")}
        invalid = max(t["invalid"] for t in ts)
        ratio = statistics.median(f["ratios"]) if f["ratios"] else float("nan")
        print(f"| {h} | {q} | {hours:.2f} | {base / hours:.2f}x | {rt:.0f}x | "
              f"{w['penetration_mm']:.2f} mm | {w['gap_um']:.3f} µm | {w['speed']:.2f} m/s | "
              f"{w['range']:.4f} rad | {invalid} | {ratio:.3f} | {f['within']} of "
              f"{f['robots']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
