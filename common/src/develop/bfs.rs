//! Breadth-first search: a FIFO queue from the core; every face of a popped module is queried
//! in canonical order until the body is full.

use super::Growth;
use std::collections::VecDeque;

pub(super) fn grow(g: &mut Growth<'_>) {
    let mut queue = VecDeque::from([0usize]);
    while let Some(index) = queue.pop_front() {
        for &face in g.faces(index) {
            if g.is_full() {
                return;
            }
            if let Some(child) = g.query(index, face) {
                queue.push_back(child);
            }
        }
    }
}
