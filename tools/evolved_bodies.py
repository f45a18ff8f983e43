#!/usr/bin/env python3
"""The `evolved` set of `coevo bench`: bodies that evolution actually makes, from a study's
database (docs/cli.md, "Speed: `coevo bench`"; coordinator/data/README.md says how the committed set was made).

    python3 tools/evolved_bodies.py STUDY.sqlite > coordinator/data/evolved-bodies.json

From the *evolving-body* runs of the study (the frozen-body controls never change their
bodies) it takes:

* the hinge distribution of every individual they evaluated (all generations): what a run
  pays for, which `coevo bench` turns into the projected CPU hours of a paper-preset run;
* the bodies of the final populations, distinct trees only, up to PER_HINGES of each hinge
  count (the most frequent trees first, then the lowest run and id), so the set spans the
  hinge counts evolution reaches, weighted toward none.

Only the standard library; reads the database read-only (works while a study runs: it then
takes each run's last completed generation).
"""
import collections
import json
import pathlib
import sqlite3
import sys

PER_HINGES = 3


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: evolved_bodies.py STUDY.sqlite")
    db = sqlite3.connect(pathlib.Path(sys.argv[1]).resolve().as_uri() + "?mode=ro", uri=True)
    science = db.execute("SELECT value FROM meta WHERE key = 'science_version'").fetchone()[0]
    runs = db.execute(
        "SELECT run_id, query, system, repetition, seed, config FROM runs WHERE body = 'evolving' ORDER BY run_id"
    ).fetchall()
    if not runs:
        sys.exit("no evolving-body runs in this database")
    distribution = collections.Counter()
    finals = collections.defaultdict(list)  # tree text -> [(run, id, generation, query)]
    generations = {}
    for run_id, query, system, repetition, seed, config in runs:
        for (measures,) in db.execute(
            "SELECT measures FROM individuals WHERE run_id = ? AND error IS NULL", (run_id,)
        ):
            distribution[json.loads(measures)["h"]] += 1
        last = db.execute(
            "SELECT generation, population FROM generations WHERE run_id = ? ORDER BY generation DESC LIMIT 1",
            (run_id,),
        ).fetchone()
        if last is None:
            continue
        generation, population = last
        generations[run_id] = generation
        ids = json.loads(population)
        for i in ids:
            row = db.execute(
                "SELECT tree, measures, generation FROM individuals WHERE run_id = ? AND id = ?",
                (run_id, i),
            ).fetchone()
            tree, measures, born = row
            canonical = json.dumps(json.loads(tree), sort_keys=True)
            finals[canonical].append((run_id, i, born, generation, query, json.loads(measures)["h"]))
    by_hinges = collections.defaultdict(list)
    for tree, seen in finals.items():
        run_id, i, born, final, query, hinges = min(seen)
        by_hinges[hinges].append((-len(seen), run_id, i, born, final, query, tree))
    bodies = []
    for hinges in sorted(by_hinges):
        if hinges == 0:
            continue  # never simulated: nothing to time
        for count, run_id, i, born, final, query, tree in sorted(by_hinges[hinges])[:PER_HINGES]:
            bodies.append(
                {
                    "name": f"evolved-{query}-h{hinges}-r{run_id}-i{i}",
                    "query": query,
                    "run": run_id,
                    "individual": i,
                    "generation": born,
                    "final_generation": final,
                    "hinges": hinges,
                    "copies_in_final_populations": -count,
                    "tree": json.loads(tree),
                }
            )
    out = {
        "made_by": "tools/evolved_bodies.py (see coordinator/data/README.md)",
        "science_version": int(science),
        "runs": [
            {"run": r[0], "query": r[1], "system": r[2], "repetition": r[3], "seed": r[4],
             "final_generation": generations.get(r[0])}
            for r in runs
        ],
        "hinge_distribution": {str(h): distribution[h] for h in sorted(distribution)},
        "bodies": bodies,
    }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
