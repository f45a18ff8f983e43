//! The CPG network (docs/science.md section 4): one oscillator (x_i, y_i) per hinge,
//! `dx_i/dt = w_i y_i + sum_j c_ij x_j`, `dy_i/dt = -w_i x_i` with antisymmetric couplings
//! (c_ab = w, c_ba = -w for a stored connection weight w), integrated by classic RK4, output
//! `tanh(x_i)`.

use crate::genotype::brain::BrainLayout;

/// The paper's initial state of every neuron: sqrt(2)/2 (the original code used pi/4).
pub const DEFAULT_INITIAL_STATE: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// A CPG network for one body: a linear system ds/dt = M s over s = (x_0.., y_0..).
#[derive(Debug, Clone, PartialEq)]
pub struct Cpg {
    n: usize,
    /// Row-major 2n x 2n system matrix.
    matrix: Vec<f64>,
    state: Vec<f64>,
    scratch: [Vec<f64>; 5],
}

impl Cpg {
    /// The network of a body with the given layout and weight vector (the learner's vector).
    pub fn new(layout: &BrainLayout, weights: &[f64], initial_state: f64) -> Cpg {
        assert_eq!(
            weights.len(),
            layout.len(),
            "weight vector of the wrong length"
        );
        let own: Vec<f64> = layout.hinges().iter().map(|h| weights[h.own]).collect();
        let mut couplings = Vec::new();
        for c in layout.connections() {
            couplings.push((c.owner, c.other, weights[c.weight]));
        }
        Cpg::from_weights(&own, &couplings, initial_state)
    }

    /// A network from own weights and couplings (owner, other, weight).
    pub fn from_weights(own: &[f64], couplings: &[(usize, usize, f64)], initial_state: f64) -> Cpg {
        let n = own.len();
        let dim = 2 * n;
        let mut matrix = vec![0.0; dim * dim];
        for (i, &w) in own.iter().enumerate() {
            matrix[i * dim + (n + i)] += w; // dx_i += w_i y_i
            matrix[(n + i) * dim + i] -= w; // dy_i -= w_i x_i
        }
        for &(a, b, w) in couplings {
            matrix[a * dim + b] += w; // dx_a += w x_b
            matrix[b * dim + a] -= w; // dx_b -= w x_a
        }
        Cpg {
            n,
            matrix,
            state: vec![initial_state; dim],
            scratch: std::array::from_fn(|_| vec![0.0; dim]),
        }
    }

    /// Number of hinges.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when there is no hinge.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The state (x_0.., y_0..).
    pub fn state(&self) -> &[f64] {
        &self.state
    }

    fn derivative(matrix: &[f64], s: &[f64], out: &mut [f64]) {
        let dim = s.len();
        for (i, o) in out.iter_mut().enumerate() {
            let row = &matrix[i * dim..(i + 1) * dim];
            *o = row.iter().zip(s).map(|(m, v)| m * v).sum();
        }
    }

    /// Advances the state by `dt` with one classic RK4 step.
    pub fn step(&mut self, dt: f64) {
        let dim = self.state.len();
        let [k1, k2, k3, k4, tmp] = &mut self.scratch;
        Cpg::derivative(&self.matrix, &self.state, k1);
        for i in 0..dim {
            tmp[i] = self.state[i] + 0.5 * dt * k1[i];
        }
        Cpg::derivative(&self.matrix, tmp, k2);
        for i in 0..dim {
            tmp[i] = self.state[i] + 0.5 * dt * k2[i];
        }
        Cpg::derivative(&self.matrix, tmp, k3);
        for i in 0..dim {
            tmp[i] = self.state[i] + dt * k3[i];
        }
        Cpg::derivative(&self.matrix, tmp, k4);
        for i in 0..dim {
            self.state[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }

    /// The outputs tanh(x_i) in [-1, 1], one per hinge in canonical order.
    pub fn outputs(&self, out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(&self.state[..self.n]) {
            *o = libm::tanh(*x);
        }
    }
}
