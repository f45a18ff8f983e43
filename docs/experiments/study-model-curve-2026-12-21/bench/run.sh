#!/bin/bash
B=${COEVO:-target/release/coevo}
declare -A S
S[v4_40]="--physics-hz 40"
S[a40]="--physics-hz 40 --armature 0.002 --multibody-damping 0"
S[a80]="--physics-hz 80 --armature 0.002 --multibody-damping 0"
S[a120]="--physics-hz 120 --armature 0.002 --multibody-damping 0"
S[a80i2]="--physics-hz 80 --solver-iterations 2 --armature 0.002 --multibody-damping 0"
S[a80i8]="--physics-hz 80 --solver-iterations 8 --armature 0.002 --multibody-damping 0"
for r in 0 1; do for n in v4_40 a40 a80 a120 a80i2 a80i8; do
  [ -s ${n}_r$r.json ] || $B bench --json --no-learning-job --runs 2 ${S[$n]} > ${n}_r$r.json 2>/dev/null
done; done
echo finished
