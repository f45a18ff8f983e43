#!/usr/bin/env python3
"""Check coevo's MJCF export in a real MuJoCo, and drive it with coevo's servo targets.

Needs only the `mujoco` package from PyPI (MuJoCo 2.3.7, the version Revolve2 1.2.4 pins, and
current MuJoCo are both tested by `cargo test --workspace`, see tests/tests/system/mujoco.rs):

    python3 -m venv venv && venv/bin/pip install mujoco==2.3.7

Two commands, each printing one JSON object:

    mujoco_replay.py check MODEL.xml [--steps N]
        Loads the model, reports MuJoCo's version, the total mass, the bodies, hinges and
        actuators, and steps it N times (default 1000) with zero controls, reporting whether
        every position stayed finite.

    mujoco_replay.py replay MODEL.xml TARGETS.csv
        Drives the model with the servo target of every hinge at every control step (the CSV
        that `coevo replay --targets` writes: a `# ` comment line with rapier's figures, then
        `t,hinge0,hinge1,...`, one row per control step), holding each target until the next
        row, and prints MuJoCo's displacement of the core in the floor plane next to rapier's.

The model integrates with MuJoCo's own step (1 ms RK4, as the study's Revolve2 does; rapier's
1/physics_hz step, 1/40 s by default, makes MuJoCo diverge), so the number of MuJoCo steps per
control step is the CSV's control period over that timestep. MuJoCo and rapier are different
engines (contacts, solver, joint model): expect the same order of displacement and direction,
not the same numbers (docs/cli.md, "Checking the physics").
"""

import argparse
import csv
import json
import math
import sys


def load(path):
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_path(path)
    except Exception as e:  # MuJoCo raises ValueError with the XML error's text
        sys.exit(f"mujoco_replay: MuJoCo {mujoco.__version__} refuses {path}: {e}")
    return mujoco, model


def core_xy(data):
    # Body 0 is the world; body 1 is the core (link0, the one with the free joint).
    return float(data.xpos[1][0]), float(data.xpos[1][1])


def check(args):
    mujoco, model = load(args.model)
    data = mujoco.MjData(model)
    finite = True
    for _ in range(args.steps):
        mujoco.mj_step(model, data)
        if not all(math.isfinite(v) for v in data.qpos):
            finite = False
            break
    # MuJoCo resets a diverging simulation and only warns: count those warnings too.
    unstable = int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
    hinges = sum(1 for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE)
    print(
        json.dumps(
            {
                "mujoco_version": mujoco.__version__,
                "total_mass": float(sum(model.body_mass)),
                "bodies": int(model.nbody) - 1,
                "hinges": hinges,
                "actuators": int(model.nu),
                "timestep": float(model.opt.timestep),
                "steps": args.steps,
                "finite": finite,
                "unstable_warnings": unstable,
                "core_position": [float(v) for v in data.xpos[1]],
            }
        )
    )


def read_targets(path):
    rapier = {}
    rows = []
    with open(path, newline="") as f:
        lines = f.read().splitlines()
    body = []
    for line in lines:
        if line.startswith("# "):
            rapier.update(json.loads(line[2:]))
        elif line.strip():
            body.append(line)
    reader = csv.reader(body)
    header = next(reader, None)
    if not header or header[0] != "t":
        sys.exit(f"mujoco_replay: {path} is not a targets CSV (its header must start with t)")
    for n, row in enumerate(reader, start=2):
        try:
            rows.append([float(v) for v in row])
        except ValueError:
            sys.exit(f"mujoco_replay: {path} row {n} is not numbers: {row}")
        if len(row) != len(header):
            sys.exit(f"mujoco_replay: {path} row {n} has {len(row)} columns, the header {len(header)}")
    return header, rows, rapier


def replay(args):
    mujoco, model = load(args.model)
    header, rows, rapier = read_targets(args.targets)
    hinges = len(header) - 1
    if hinges != model.nu:
        sys.exit(f"mujoco_replay: {args.targets} has {hinges} hinge columns, the model {model.nu} actuators")
    if len(rows) < 2:
        sys.exit(f"mujoco_replay: {args.targets} has fewer than two control steps")
    period = rows[1][0] - rows[0][0]
    per_control = max(1, round(period / model.opt.timestep))
    # Column hingeK drives actuator servoK (the export names them so).
    actuator = []
    for name in header[1:]:
        k = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "servo" + name.removeprefix("hinge"))
        if k < 0:
            sys.exit(f"mujoco_replay: the model has no actuator for column {name}")
        actuator.append(k)
    data = mujoco.MjData(model)
    # Settle as rapier does before the episode (the CSV says how long), targets at zero.
    for _ in range(round(rapier.get("settle_seconds", 0.0) / model.opt.timestep)):
        mujoco.mj_step(model, data)
    start = core_xy(data)
    for row in rows:
        for k, v in zip(actuator, row[1:]):
            data.ctrl[k] = v
        for _ in range(per_control):
            mujoco.mj_step(model, data)
    end = core_xy(data)
    dx, dy = end[0] - start[0], end[1] - start[1]
    out = {
        "mujoco_version": mujoco.__version__,
        "control_steps": len(rows),
        "physics_steps_per_control_step": per_control,
        "mujoco_displacement": math.hypot(dx, dy),
        "mujoco_delta": [dx, dy],
        "finite": all(math.isfinite(v) for v in data.qpos),
        "unstable_warnings": int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number),
    }
    for key in ("rapier_displacement", "rapier_delta", "run", "individual"):
        if key in rapier:
            out[key] = rapier[key]
    print(json.dumps(out))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="load, weigh and step a model")
    c.add_argument("model")
    c.add_argument("--steps", type=int, default=1000)
    r = sub.add_parser("replay", help="drive a model with coevo's servo targets")
    r.add_argument("model")
    r.add_argument("targets")
    args = p.parse_args()
    check(args) if args.command == "check" else replay(args)


if __name__ == "__main__":
    main()
