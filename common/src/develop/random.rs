//! Random query: a fixed number of queries, each of a socket drawn uniformly among all open
//! sockets (faces of placed modules not yet queried), from the genotype's own stream.

use super::Growth;
use crate::rng::{below, from_u64};

pub(super) fn grow(g: &mut Growth<'_>, query_seed: u64, queries: usize) {
    let mut rng = from_u64(query_seed);
    // Open sockets in the order they were opened; a drawn socket is removed, keeping the order
    // of the rest, so the list (and with it every later draw) is a function of the seed.
    let mut open: Vec<(usize, crate::body::Face)> = g.faces(0).iter().map(|&f| (0, f)).collect();
    for _ in 0..queries {
        if open.is_empty() || g.is_full() {
            return;
        }
        let (index, face) = open.remove(below(&mut rng, open.len()));
        if let Some(child) = g.query(index, face) {
            open.extend(g.faces(child).iter().map(|&f| (child, f)));
        }
    }
}
