//! Tree-edit distance between bodies (docs/science.md section 8): ordered labelled trees with labels
//! C / B / H, an `e` leaf for every empty face, children in canonical face order, rotation not
//! labelled, unit costs; computed with Zhang and Shasha's algorithm.

use crate::body::{BodyTree, Module};

/// A body as a postorder-numbered labelled tree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelledTree {
    /// Labels in postorder.
    labels: Vec<char>,
    /// For each node (postorder), the postorder index of its leftmost leaf.
    leftmost: Vec<usize>,
}

impl LabelledTree {
    /// The labelled tree of a body.
    pub fn of(tree: &BodyTree) -> LabelledTree {
        let mut t = LabelledTree {
            labels: Vec::new(),
            leftmost: Vec::new(),
        };
        t.add(Some(tree.root()));
        t
    }

    /// Adds a subtree in postorder; returns its leftmost leaf.
    fn add(&mut self, module: Option<&Module>) -> usize {
        let mut first_leaf = None;
        let label = match module {
            None => 'e',
            Some(m) => {
                for &face in m.kind.faces() {
                    let leaf = self.add(m.child(face));
                    first_leaf.get_or_insert(leaf);
                }
                m.kind.letter()
            }
        };
        let index = self.labels.len();
        self.labels.push(label);
        let leftmost = first_leaf.unwrap_or(index);
        self.leftmost.push(leftmost);
        leftmost
    }

    /// Number of nodes (modules and empty faces).
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Never true: a body has a core.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// The bracket notation, e.g. `{C{H{e}}{e}{e}{e}}`.
    pub fn bracket(tree: &BodyTree) -> String {
        fn go(m: Option<&Module>, out: &mut String) {
            out.push('{');
            match m {
                None => out.push('e'),
                Some(m) => {
                    out.push(m.kind.letter());
                    for &face in m.kind.faces() {
                        go(m.child(face), out);
                    }
                }
            }
            out.push('}');
        }
        let mut s = String::new();
        go(Some(tree.root()), &mut s);
        s
    }

    /// Key roots: for each distinct leftmost leaf, the highest node that has it.
    fn keyroots(&self) -> Vec<usize> {
        let mut highest = vec![None; self.len()];
        for (i, &l) in self.leftmost.iter().enumerate() {
            highest[l] = Some(i);
        }
        let mut k: Vec<usize> = highest.into_iter().flatten().collect();
        k.sort_unstable();
        k
    }
}

/// The unit-cost tree-edit distance between two bodies.
pub fn tree_edit_distance(a: &BodyTree, b: &BodyTree) -> usize {
    labelled_distance(&LabelledTree::of(a), &LabelledTree::of(b))
}

/// Zhang-Shasha on two labelled trees.
pub fn labelled_distance(a: &LabelledTree, b: &LabelledTree) -> usize {
    let (n, m) = (a.len(), b.len());
    let mut td = vec![0usize; n * m];
    let mut fd = vec![0usize; (n + 1) * (m + 1)];
    let w = m + 1;
    for &i in &a.keyroots() {
        for &j in &b.keyroots() {
            let (li, lj) = (a.leftmost[i], b.leftmost[j]);
            // fd over the forests a[li..=x] and b[lj..=y], offset by one for the empty forest.
            let rows = i - li + 2;
            let cols = j - lj + 2;
            for x in 0..rows {
                for y in 0..cols {
                    fd[x * w + y] = if x == 0 {
                        y
                    } else if y == 0 {
                        x
                    } else {
                        0
                    };
                }
            }
            for x in 1..rows {
                let ai = li + x - 1;
                for y in 1..cols {
                    let bj = lj + y - 1;
                    let delete = fd[(x - 1) * w + y] + 1;
                    let insert = fd[x * w + (y - 1)] + 1;
                    if a.leftmost[ai] == li && b.leftmost[bj] == lj {
                        let rename =
                            fd[(x - 1) * w + (y - 1)] + usize::from(a.labels[ai] != b.labels[bj]);
                        let d = delete.min(insert).min(rename);
                        fd[x * w + y] = d;
                        td[ai * m + bj] = d;
                    } else {
                        let px = a.leftmost[ai] - li;
                        let py = b.leftmost[bj] - lj;
                        let subtree = fd[px * w + py] + td[ai * m + bj];
                        fd[x * w + y] = delete.min(insert).min(subtree);
                    }
                }
            }
        }
    }
    td[(n - 1) * m + (m - 1)]
}
