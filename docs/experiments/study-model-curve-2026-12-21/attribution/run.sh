#!/bin/bash
# Attribution: robots learned at 80 Hz x 1 (plate, recycling on) simulated with one part at a
# time given the reference's treatment; compared afterwards with the reference's fitness.
B=${COEVO:-target/release/coevo}; O=${OUT:-.}
for s in 1 2 3; do
  db=${DB_DIR:-db}/a80_s$s.sqlite
  run() { n=$1; shift; [ -s $O/${n}_s$s.json ] || $B fidelity --db $db --sample final --threads 2 --reference-error-robots 0 --json "$@" > $O/${n}_s$s.json.part && mv $O/${n}_s$s.json.part $O/${n}_s$s.json; }
  run iter8   --physics-hz 80 --solver-iterations 8 --collision plate --contact-recycling on
  run full    --physics-hz 80 --solver-iterations 1 --collision full --contact-recycling on
  run iter2   --physics-hz 80 --solver-iterations 2 --collision plate --contact-recycling on
  run rate480 --physics-hz 480 --solver-iterations 1 --collision plate --contact-recycling on
  run i8full  --physics-hz 80 --solver-iterations 8 --collision full --contact-recycling off
done
echo finished
