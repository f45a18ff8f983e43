//! The brain genotype's mapping, extraction and write-back, and the CPG built from it.

use coevo_common::body::{BodyTree, Face, Module, ModuleType};
use coevo_common::controller::cpg::{Cpg, DEFAULT_INITIAL_STATE};
use coevo_common::genotype::brain::{
    BrainGenotype, BrainLayout, BrainMutationConfig, OFFSETS, ROWS, SAME_COLUMN_SLOT, SLOTS,
    row_of, slot_of,
};
use coevo_common::rng::from_u64;
use std::collections::BTreeSet;

fn hinge(k: u8) -> Module {
    Module::new(ModuleType::Hinge, k)
}
fn brick() -> Module {
    Module::new(ModuleType::Brick, 0)
}

#[test]
fn rows_cover_the_grid_without_the_core() {
    let mut rows = BTreeSet::new();
    for y in -10..=10 {
        for x in -10..=10 {
            if (x, y) != (0, 0) {
                let r = row_of(x, y).unwrap();
                assert!(rows.insert(r), "row {r} twice");
            }
        }
    }
    assert_eq!(rows.len(), ROWS);
    assert_eq!(*rows.last().unwrap(), ROWS - 1);
    assert_eq!(row_of(-10, -10), Some(0));
    assert_eq!(row_of(-1, 0), Some(219));
    assert_eq!(row_of(1, 0), Some(220));
    // The core's column takes the literal formula's k = 220: the row of (1, 0).
    assert_eq!(row_of(0, 0), Some(220));
    assert_eq!(row_of(11, 0), None);
}

#[test]
fn a_hinge_in_the_cores_column_takes_row_220_and_shares_it_with_cell_1_0() {
    // front: a rotated hinge at (1,0,0) turns its brick so that its left face points up;
    // two bricks further a brick at (1,0,1) whose front hinge lands above the core, (0,0,1),
    // and whose right hinge lands in cell (1, 0) again, two tree edges from it.
    let t = BodyTree::new(
        Module::new(ModuleType::Core, 0).with(
            Face::Front,
            hinge(1).with(
                Face::Attachment,
                brick().with(
                    Face::Left,
                    brick().with(
                        Face::Left,
                        brick()
                            .with(Face::Front, hinge(0))
                            .with(Face::Right, hinge(0)),
                    ),
                ),
            ),
        ),
    )
    .unwrap();
    let layout = BrainLayout::of(&t).expect("no failure: the hinge has a row");
    let hs = layout.hinges();
    let column: Vec<_> = hs.iter().filter(|h| h.cell[..2] == [0, 0]).collect();
    assert_eq!(column.len(), 1, "{hs:?}");
    assert!(column[0].cell[2] != 0);
    assert!(
        hs.iter().all(|h| h.row == 220),
        "every hinge is in row 220: {hs:?}"
    );
    // One row, one own weight for all of them.
    assert!(hs.iter().all(|h| h.own == hs[0].own));
    // The connection between the column hinge and its neighbour in cell (1, 0): owned by the
    // first in canonical order, in the slot of the offset from it to the other.
    let c = layout
        .connections()
        .iter()
        .find(|c| hs[c.owner].cell[..2] == [0, 0] || hs[c.other].cell[..2] == [0, 0])
        .expect("the column hinge is connected");
    assert!(c.owner < c.other);
    let (o, p) = (&hs[c.owner], &hs[c.other]);
    assert_eq!(
        layout.entries()[c.weight],
        (
            220,
            slot_of(p.cell[0] - o.cell[0], p.cell[1] - o.cell[1]).unwrap()
        )
    );
    assert!(matches!(
        layout.entries()[c.weight].1,
        s if s == slot_of(1, 0).unwrap() || s == slot_of(-1, 0).unwrap()
    ));
}

#[test]
fn every_neighbour_offset_has_its_own_slot() {
    let mut slots = BTreeSet::new();
    for &(dx, dy) in OFFSETS.iter().chain(&[(0, 0)]) {
        let s = slot_of(dx, dy).unwrap();
        assert!((1..SLOTS).contains(&s));
        assert!(slots.insert(s), "slot {s} twice");
    }
    assert_eq!(slots.len(), 13);
    assert_eq!(slot_of(0, 0), Some(SAME_COLUMN_SLOT));
    assert_eq!(slot_of(3, 0), None);
    assert_eq!(slot_of(2, 1), None);
}

/// A "+" of four hinges, each with a brick and a hinge beyond it.
fn plus_with_arms() -> BodyTree {
    let arm = || hinge(0).with(Face::Attachment, brick().with(Face::Front, hinge(0)));
    BodyTree::new(
        Module::new(ModuleType::Core, 0)
            .with(Face::Front, arm())
            .with(Face::Right, arm())
            .with(Face::Back, arm())
            .with(Face::Left, arm()),
    )
    .unwrap()
}

#[test]
fn layout_lists_own_weights_then_connections() {
    let layout = BrainLayout::of(&plus_with_arms()).unwrap();
    assert_eq!(layout.hinges().len(), 8);
    // Connections: the 4 inner hinges pairwise through the core (6), each inner hinge with its
    // outer one through the brick (4).
    assert_eq!(layout.connections().len(), 10);
    assert_eq!(layout.len(), 18);
    for (i, h) in layout.hinges().iter().enumerate() {
        assert_eq!(h.own, i);
        assert_eq!(layout.entries()[h.own], (h.row, 0));
    }
    for c in layout.connections() {
        let (a, b) = (&layout.hinges()[c.owner], &layout.hinges()[c.other]);
        assert!(a.row < b.row, "the owner has the smaller row");
        let (row, slot) = layout.entries()[c.weight];
        assert_eq!(row, a.row);
        assert_eq!(
            Some(slot),
            slot_of(b.cell[0] - a.cell[0], b.cell[1] - a.cell[1])
        );
    }
    // Hinge order is canonical: front arm first.
    assert_eq!(layout.hinges()[0].path, "front");
    assert_eq!(layout.hinges()[1].path, "front/attachment/front");
}

#[test]
fn hinges_in_one_column_share_a_row_and_use_slot_13() {
    // A rotated hinge on the front (1,0,0) turns its brick (2,0,0) so that the brick's right
    // face points down and its left face up: hinges at (2,0,-1) and (2,0,1), one column.
    let t = BodyTree::new(
        Module::new(ModuleType::Core, 0).with(
            Face::Front,
            hinge(1).with(
                Face::Attachment,
                brick()
                    .with(Face::Left, hinge(0))
                    .with(Face::Right, hinge(0)),
            ),
        ),
    )
    .unwrap();
    let layout = BrainLayout::of(&t).unwrap();
    let hs = layout.hinges();
    assert_eq!(hs.len(), 3);
    // Canonical order: the brick's right face before its left.
    assert_eq!(hs[1].cell, [2, 0, -1]);
    assert_eq!(hs[2].cell, [2, 0, 1]);
    assert_eq!(hs[1].row, hs[2].row);
    // The two hinges in one column share their own weight: 2 own entries, not 3.
    assert_eq!(hs[1].own, hs[2].own);
    let same_column: Vec<_> = layout
        .connections()
        .iter()
        .filter(|c| layout.entries()[c.weight].1 == SAME_COLUMN_SLOT)
        .collect();
    assert_eq!(same_column.len(), 1);
    assert_eq!((same_column[0].owner, same_column[0].other), (1, 2));
}

#[test]
fn write_back_changes_exactly_the_used_entries() {
    let layout = BrainLayout::of(&plus_with_arms()).unwrap();
    let brain = BrainGenotype::random(&mut from_u64(3));
    let learned: Vec<f64> = layout.extract(&brain).iter().map(|w| w + 1.5).collect();
    let mut after = brain.clone();
    layout.write_back(&mut after, &learned);
    assert_eq!(layout.extract(&after), learned);
    let used: BTreeSet<(usize, usize)> = layout.entries().iter().copied().collect();
    let mut changed = 0;
    for r in 0..ROWS {
        for s in 0..SLOTS {
            if used.contains(&(r, s)) {
                assert_ne!(after.get(r, s), brain.get(r, s));
                changed += 1;
            } else {
                assert_eq!(after.get(r, s).to_bits(), brain.get(r, s).to_bits());
            }
        }
    }
    assert_eq!(changed, layout.len());
}

#[test]
fn brain_initialisation_and_mutation_have_their_statistics() {
    let brain = BrainGenotype::random(&mut from_u64(1));
    let w = brain.weights();
    let mean = w.iter().sum::<f64>() / w.len() as f64;
    let sd = (w.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / w.len() as f64).sqrt();
    assert!(
        mean.abs() < 0.05 && (sd - 1.0).abs() < 0.05,
        "N(0,1)? mean {mean}, sd {sd}"
    );
    let mut m = brain.clone();
    m.mutate(&BrainMutationConfig::default(), &mut from_u64(2));
    let deltas: Vec<f64> = m.weights().iter().zip(w).map(|(a, b)| a - b).collect();
    let moved = deltas.iter().filter(|d| **d != 0.0).count() as f64 / deltas.len() as f64;
    assert!((moved - 0.8).abs() < 0.03, "share mutated {moved}");
    let nz: Vec<f64> = deltas.into_iter().filter(|d| *d != 0.0).collect();
    let sd = (nz.iter().map(|d| d * d).sum::<f64>() / nz.len() as f64).sqrt();
    assert!((sd - 0.5).abs() < 0.03, "mutation sd {sd}");
}

#[test]
fn brains_serialise_and_reject_corruption() {
    let brain = BrainGenotype::random(&mut from_u64(4));
    let text = serde_json::to_string(&brain).unwrap();
    let back: BrainGenotype = serde_json::from_str(&text).unwrap();
    assert_eq!(back, brain);
    let short = serde_json::json!({"format": 1, "rows": 440, "slots": 14, "weights": [0.0, 1.0]});
    let e = serde_json::from_value::<BrainGenotype>(short).unwrap_err();
    assert!(e.to_string().contains("440 x 14"), "{e}");
}

#[test]
fn a_single_hinge_oscillates_at_its_weight() {
    let w = 2.3;
    let dt = 0.01;
    let mut cpg = Cpg::from_weights(&[w], &[], DEFAULT_INITIAL_STATE);
    let (x0, y0) = (DEFAULT_INITIAL_STATE, DEFAULT_INITIAL_STATE);
    for k in 1..=1000 {
        cpg.step(dt);
        let t = k as f64 * dt;
        let x = x0 * (w * t).cos() + y0 * (w * t).sin();
        let y = y0 * (w * t).cos() - x0 * (w * t).sin();
        assert!((cpg.state()[0] - x).abs() < 1e-6, "x at t={t}");
        assert!((cpg.state()[1] - y).abs() < 1e-6, "y at t={t}");
    }
}

#[test]
fn rk4_error_shrinks_with_the_fourth_power_of_the_step() {
    let w = 3.0;
    let error = |dt: f64| {
        let steps = (4.0 / dt).round() as usize;
        let mut cpg = Cpg::from_weights(&[w], &[], 0.5);
        for _ in 0..steps {
            cpg.step(dt);
        }
        let t = steps as f64 * dt;
        let exact = 0.5 * (w * t).cos() + 0.5 * (w * t).sin();
        (cpg.state()[0] - exact).abs()
    };
    let (e1, e2, e3) = (error(0.2), error(0.1), error(0.05));
    assert!(e2 < e1 && e3 < e2);
    let order = (e1 / e2).log2();
    assert!((3.5..4.6).contains(&order), "observed order {order}");
}

#[test]
fn couplings_are_antisymmetric_and_conserve_energy() {
    // ds/dt = M s with M antisymmetric: |s| is conserved by the exact flow.
    let layout = BrainLayout::of(&plus_with_arms()).unwrap();
    let weights: Vec<f64> = (0..layout.len()).map(|i| 0.3 + 0.1 * i as f64).collect();
    let mut cpg = Cpg::new(&layout, &weights, DEFAULT_INITIAL_STATE);
    let norm = |s: &[f64]| s.iter().map(|v| v * v).sum::<f64>();
    let start = norm(cpg.state());
    for _ in 0..200 {
        cpg.step(0.01);
    }
    assert!((norm(cpg.state()) - start).abs() / start < 1e-6);
    let mut out = vec![0.0; cpg.len()];
    cpg.outputs(&mut out);
    assert!(out.iter().all(|o| (-1.0..=1.0).contains(o)));
}

#[test]
fn a_clone_shares_its_weights_until_either_is_changed() {
    let brain = BrainGenotype::random(&mut from_u64(8));
    let mut written = brain.clone();
    assert_eq!(
        written.weights().as_ptr(),
        brain.weights().as_ptr(),
        "shared"
    );
    let old = brain.get(3, 4);
    written.set(3, 4, old + 1.0);
    assert_ne!(written.weights().as_ptr(), brain.weights().as_ptr());
    assert_eq!(brain.get(3, 4), old, "the original is untouched");
    assert_eq!(written.get(3, 4), old + 1.0);
    let mut mutated = brain.clone();
    mutated.mutate(
        &BrainMutationConfig {
            rate: 1.0,
            sigma: 1.0,
        },
        &mut from_u64(9),
    );
    assert!(
        mutated
            .weights()
            .iter()
            .zip(brain.weights())
            .all(|(a, b)| a != b)
    );
    assert_eq!(
        brain,
        BrainGenotype::from_le_bytes(&brain.to_le_bytes()).unwrap()
    );
}

#[test]
fn the_binary_form_round_trips_and_refuses_corruption() {
    let brain = BrainGenotype::random(&mut from_u64(8));
    let bytes = brain.to_le_bytes();
    assert_eq!(bytes.len(), ROWS * SLOTS * 8);
    assert_eq!(
        &*brain.le_bytes(),
        &bytes[..],
        "the borrowed form is the same bytes"
    );
    assert_eq!(bytes[..8], brain.get(0, 0).to_le_bytes());
    #[cfg(target_endian = "little")]
    assert!(
        matches!(brain.le_bytes(), std::borrow::Cow::Borrowed(_)),
        "no copy on a little-endian machine"
    );
    assert_eq!(BrainGenotype::from_le_bytes(&bytes).unwrap(), brain);
    assert!(
        BrainGenotype::from_le_bytes(&bytes[1..])
            .unwrap_err()
            .contains("bytes")
    );
    let mut bad = bytes.clone();
    bad[8..16].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(
        BrainGenotype::from_le_bytes(&bad)
            .unwrap_err()
            .contains("row 0, slot 1")
    );
}

#[test]
fn some_rows_round_trip_with_zeros_elsewhere_and_refuse_corruption() {
    let brain = BrainGenotype::random(&mut from_u64(9));
    let rows = [3, 220, 439];
    let bytes = brain.rows_to_le_bytes(&rows);
    assert_eq!(bytes.len(), rows.len() * SLOTS * 8);
    let back = BrainGenotype::from_rows_le_bytes(&rows, &bytes).unwrap();
    for r in 0..ROWS {
        for s in 0..SLOTS {
            let expected = if rows.contains(&r) {
                brain.get(r, s)
            } else {
                0.0
            };
            assert_eq!(back.get(r, s).to_bits(), expected.to_bits(), "({r}, {s})");
        }
    }
    assert_eq!(
        BrainGenotype::from_rows_le_bytes(&[], &[]).unwrap(),
        BrainGenotype::zeros()
    );
    let refused =
        |rows: &[usize], bytes: &[u8]| BrainGenotype::from_rows_le_bytes(rows, bytes).unwrap_err();
    assert!(refused(&[3, 220, 440], &bytes).contains("row 440 is out of range"));
    assert!(refused(&[220, 3, 439], &bytes).contains("strictly increasing"));
    assert!(refused(&[3, 3, 439], &bytes).contains("strictly increasing"));
    assert!(refused(&rows, &bytes[8..]).contains("3 brain rows are 336 bytes"));
    let mut bad = bytes.clone();
    bad[SLOTS * 8 + 16..SLOTS * 8 + 24].copy_from_slice(&f64::INFINITY.to_le_bytes());
    assert!(refused(&rows, &bad).contains("row 220, slot 2 is not finite"));
}

#[test]
fn a_layouts_rows_are_the_distinct_rows_of_its_entries() {
    let layout = BrainLayout::of(&plus_with_arms()).unwrap();
    let rows = layout.rows();
    // One row per hinge, whatever its connections: the hinges' own cells, increasing.
    let mut own: Vec<usize> = layout.hinges().iter().map(|h| h.row).collect();
    own.sort_unstable();
    own.dedup();
    assert_eq!(rows, own);
    assert!(rows.windows(2).all(|w| w[0] < w[1]));
    assert!(rows.len() >= 2 && rows.len() < layout.len());
    // Extraction reads nothing outside them.
    let brain = BrainGenotype::random(&mut from_u64(10));
    let only = BrainGenotype::from_rows_le_bytes(&rows, &brain.rows_to_le_bytes(&rows)).unwrap();
    assert_eq!(layout.extract(&only), layout.extract(&brain));
}
