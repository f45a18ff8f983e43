//! Hand-worked cases for the traits Revolve2 gets wrong or names differently (docs/science.md section 9):
//! symmetry, limbs, and the small-body conventions.

use coevo_common::body::{BodyTree, Face, Module, ModuleType};
use coevo_common::measures::measure;
use coevo_common::measures::traits::max_limbs;

fn hinge() -> Module {
    Module::new(ModuleType::Hinge, 0)
}
fn brick() -> Module {
    Module::new(ModuleType::Brick, 0)
}
fn core() -> Module {
    Module::new(ModuleType::Core, 0)
}

#[test]
fn a_single_core_has_zero_symmetry_and_no_limbs() {
    let m = measure(&BodyTree::core_only(), 10).unwrap();
    assert_eq!(m.symmetry, 0.0);
    assert_eq!(m.rel_num_limbs, 0.0);
    assert_eq!(m.branching, 0.0);
    assert_eq!(m.length_of_limbs, 0.0);
    assert_eq!(m.joints, 0.0);
    assert_eq!((m.depth, m.width, m.height), (1, 1, 1));
    assert_eq!(m.rel_size, 0.1);
    assert_eq!(m.coverage, 1.0);
    assert_eq!(m.proportion, 1.0);
}

#[test]
fn a_plus_of_four_hinges_is_fully_symmetric() {
    let plus = core()
        .with(Face::Front, hinge())
        .with(Face::Right, hinge())
        .with(Face::Back, hinge())
        .with(Face::Left, hinge());
    let m = measure(&BodyTree::new(plus).unwrap(), 10).unwrap();
    assert_eq!(m.symmetry, 1.0);
    // 4 leaves of at most 4 (m = 5 < 6: l_max = m - 1).
    assert_eq!(m.leaves, 4);
    assert_eq!(m.rel_num_limbs, 1.0);
    // The core has all 4 faces occupied; min(floor(3/3), 1 + 0) = 1.
    assert_eq!(m.branching, 1.0);
    assert_eq!(m.coverage, 5.0 / 9.0);
}

#[test]
fn an_l_is_less_than_symmetric() {
    // Two bricks forward, two to the left: cells (1,0) (2,0) (0,1) (0,2).
    let l = core()
        .with(Face::Front, brick().with(Face::Front, brick()))
        .with(Face::Left, brick().with(Face::Front, brick()));
    let m = measure(&BodyTree::new(l).unwrap(), 10).unwrap();
    // Plane x = 0: off-plane (1,0) (2,0), mirrors (-1,0) (-2,0) empty: 0. Plane y = 0: off-plane
    // (0,1) (0,2), mirrors empty: 0. Plane z = 0: no module off it. So 0 < 1.
    assert_eq!(m.symmetry, 0.0);
    assert!(m.symmetry < 1.0);
    // An L with one arm mirrored: front arm and back arm, plus one brick left.
    let t = core()
        .with(Face::Front, brick())
        .with(Face::Back, brick())
        .with(Face::Left, brick());
    let m = measure(&BodyTree::new(t).unwrap(), 10).unwrap();
    // x = 0: (1,0,0) and (-1,0,0) mirror each other: 2 of 2 = 1. y = 0: (0,1) unmatched: 0.
    assert_eq!(m.symmetry, 1.0);
    let asym = core()
        .with(Face::Front, brick().with(Face::Left, brick()))
        .with(Face::Back, brick());
    let m = measure(&BodyTree::new(asym).unwrap(), 10).unwrap();
    // x = 0: off-plane (1,0) (1,1) (-1,0): (1,0) and (-1,0) match, (1,1) does not: 2/3.
    // y = 0: off-plane (1,1) only, mirror (1,-1) empty: 0.
    assert!((m.symmetry - 2.0 / 3.0).abs() < 1e-15);
}

#[test]
fn symmetry_needs_the_same_type_in_the_mirror_cell() {
    let t = core().with(Face::Left, hinge()).with(Face::Right, brick());
    let m = measure(&BodyTree::new(t).unwrap(), 10).unwrap();
    assert_eq!(m.symmetry, 0.0);
}

#[test]
fn three_d_bodies_use_the_z_plane() {
    // A rotated hinge on the front turns its brick child's left face upward.
    let tower = core().with(
        Face::Front,
        Module::new(ModuleType::Hinge, 1).with(
            Face::Attachment,
            brick().with(Face::Left, brick()).with(Face::Right, brick()),
        ),
    );
    let tree = BodyTree::new(tower).unwrap();
    let m = measure(&tree, 10).unwrap();
    assert_eq!(m.height, 3);
    // z = 0 plane: the bricks above and below mirror each other: 2 of 2.
    assert_eq!(m.symmetry, 1.0);
}

#[test]
fn limb_maximum_follows_the_formula() {
    let expected = [0, 0, 1, 2, 3, 4, 4, 5, 6, 6, 7, 8, 8];
    for (m, &l) in expected.iter().enumerate() {
        assert_eq!(max_limbs(m), l, "m = {m}");
    }
}

#[test]
fn snake_limbs_and_joints() {
    // core - hinge - brick - hinge: one leaf (the last hinge); of m - 2 = 2, the first hinge
    // and the brick have exactly one child; one hinge of two has a child.
    let snake = core().with(
        Face::Front,
        hinge().with(Face::Attachment, brick().with(Face::Front, hinge())),
    );
    let m = measure(&BodyTree::new(snake).unwrap(), 10).unwrap();
    assert_eq!(m.leaves, 1);
    assert_eq!(m.rel_num_limbs, 1.0 / 3.0);
    assert_eq!(m.length_of_limbs, 1.0);
    assert_eq!(m.joints, 0.5);
    assert_eq!(m.proportion, 0.25);
}
