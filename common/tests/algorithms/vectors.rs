//! The science against reference data computed by other tools (see `common/tests/data/README.md`):
//! Revolve2's grid cells and morphological measures, and APTED's tree-edit distances.

use coevo_common::body::{BodyTree, place};
use coevo_common::measures::ted::LabelledTree;
use coevo_common::measures::{measure, tree_edit_distance};
use serde_json::Value;
use std::collections::BTreeMap;

fn load(name: &str) -> Value {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect("test data")).expect("json")
}

fn bodies() -> Vec<(String, BodyTree, Value)> {
    load("morph_measures.json")["bodies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            let name = b["name"].as_str().unwrap().to_string();
            let tree = BodyTree::from_json(&b["tree"]).unwrap_or_else(|e| panic!("{name}: {e}"));
            (name, tree, b["measures"].clone())
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12
}

#[test]
fn there_are_thirty_reference_bodies() {
    assert_eq!(bodies().len(), 30);
}

#[test]
fn grid_cells_match_revolve2() {
    for (name, tree, reference) in bodies() {
        let ours: BTreeMap<String, [i32; 3]> = place(tree.root())
            .unwrap()
            .into_iter()
            .map(|p| (p.path, p.cell))
            .collect();
        let modules = reference["modules_dfs"].as_array().unwrap();
        assert_eq!(ours.len(), modules.len(), "{name}: module count");
        for m in modules {
            let path = m["path"].as_str().unwrap();
            let cell: Vec<i32> = m["grid_cell_rel_core"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_i64().unwrap() as i32)
                .collect();
            assert_eq!(
                ours.get(path).map(|c| c.to_vec()),
                Some(cell),
                "{name}: cell of `{path}`"
            );
        }
    }
}

#[test]
fn measures_match_revolve2() {
    for (name, tree, r) in bodies() {
        let ours = measure(&tree, 10).unwrap();
        let int = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{name}: {k}")) as usize;
        let float = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{name}: {k}"));
        assert_eq!(ours.m, int("num_modules"), "{name}: m");
        assert_eq!(ours.b, int("num_bricks"), "{name}: b");
        assert_eq!(ours.h, int("num_active_hinges"), "{name}: h");
        assert_eq!(ours.depth as usize, int("bounding_box_depth"), "{name}: D");
        assert_eq!(ours.width as usize, int("bounding_box_width"), "{name}: W");
        assert_eq!(
            ours.height as usize,
            int("bounding_box_height"),
            "{name}: H"
        );
        assert_eq!(
            ours.leaves,
            int("num_single_neighbour_modules"),
            "{name}: leaves"
        );
        for (field, value) in [
            ("branching", ours.branching),
            ("length_of_limbs", ours.length_of_limbs),
            ("coverage", ours.coverage),
            ("derived_rel_num_bricks", ours.rel_num_bricks),
            ("derived_rel_num_hinges", ours.rel_num_hinges),
        ] {
            assert!(
                close(value, float(field)),
                "{name}: {field}: ours {value}, Revolve2 {}",
                float(field)
            );
        }
        if let Some(p) = r["proportion_2d"].as_f64() {
            assert!(
                close(ours.proportion, p),
                "{name}: proportion {} vs {p}",
                ours.proportion
            );
        }
    }
}

#[test]
fn tree_edit_distances_match_apted() {
    let trees: BTreeMap<String, BodyTree> = bodies().into_iter().map(|(n, t, _)| (n, t)).collect();
    let pairs = load("tree_edit_distance.json")["pairs"]
        .as_array()
        .unwrap()
        .clone();
    assert!(pairs.len() >= 40);
    for p in pairs {
        let (a, b) = (p["a"].as_str().unwrap(), p["b"].as_str().unwrap());
        let (ta, tb) = (&trees[a], &trees[b]);
        assert_eq!(
            LabelledTree::bracket(ta),
            p["bracket_a"].as_str().unwrap(),
            "{a}"
        );
        assert_eq!(
            LabelledTree::bracket(tb),
            p["bracket_b"].as_str().unwrap(),
            "{b}"
        );
        let expected = p["ted"].as_u64().unwrap() as usize;
        assert_eq!(tree_edit_distance(ta, tb), expected, "ted({a}, {b})");
        assert_eq!(tree_edit_distance(tb, ta), expected, "ted({b}, {a})");
    }
}
