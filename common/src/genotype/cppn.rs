//! The CPPN body genome and its NEAT operators (docs/science.md section 2).
//!
//! A genome is a list of node genes and link genes. Inputs (x, y, z, depth, bias) are nodes
//! 0..5, outputs (brick, hinge, empty, rotate-0, rotate-90) nodes 5..10, hidden nodes 10 and
//! up. Links carry innovation numbers from a per-run [`InnovationTracker`], which is part of
//! the run's state. The network is kept feed-forward by every operator and checked when a
//! genome is read; [`CppnGenome::compile`] orders it topologically for evaluation.

use crate::rng::{below, chance, uniform_in};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Number of CPPN inputs: x, y, z, depth, bias.
pub const NUM_INPUTS: u32 = 5;
/// Number of CPPN outputs: brick, hinge, empty, rotate-0, rotate-90.
pub const NUM_OUTPUTS: u32 = 5;
/// The first hidden node id.
pub const FIRST_HIDDEN: u32 = NUM_INPUTS + NUM_OUTPUTS;
/// The version of the genome's serialised form.
pub const GENOME_FORMAT: u32 = 1;

/// A node's activation function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// tanh(x)
    Tanh,
    /// 1 if x > 0 else -1
    Step,
    /// 2 exp(-x^2) - 1
    Gauss,
    /// sin(pi x)
    Sine,
    /// x
    Identity,
}

impl Activation {
    /// The activations a hidden node can draw.
    pub const HIDDEN: [Activation; 5] = [
        Activation::Tanh,
        Activation::Step,
        Activation::Gauss,
        Activation::Sine,
        Activation::Identity,
    ];

    /// Applies the function.
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Activation::Tanh => libm::tanh(x),
            Activation::Step => {
                if x > 0.0 {
                    1.0
                } else {
                    -1.0
                }
            }
            Activation::Gauss => 2.0 * libm::exp(-x * x) - 1.0,
            Activation::Sine => libm::sin(std::f64::consts::PI * x),
            Activation::Identity => x,
        }
    }
}

/// A node's place in the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeRole {
    /// An input (identity, no in-links).
    Input,
    /// An output (tanh).
    Output,
    /// A hidden node.
    Hidden,
}

/// A node gene.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NodeGene {
    /// Unique within the run (split nodes are numbered by the tracker).
    pub id: u32,
    /// Input, output or hidden.
    pub role: NodeRole,
    /// Its activation function.
    pub activation: Activation,
}

/// A link gene.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkGene {
    /// The run-wide innovation number of the (from, to) pair.
    pub innovation: u64,
    /// Source node id.
    pub from: u32,
    /// Target node id.
    pub to: u32,
    /// The weight.
    pub weight: f64,
}

/// Why a genome is invalid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GenomeError {
    /// The serialised form could not be read.
    #[error("genome is not readable: {0}")]
    Unreadable(String),
    /// The serialised form has another version.
    #[error("genome format {found} is not supported (this build reads format {GENOME_FORMAT})")]
    Format {
        /// The version found.
        found: u32,
    },
    /// A structural rule is broken.
    #[error("invalid genome: {0}")]
    Invalid(String),
}

/// Mutation settings of the CPPN (docs/science.md section 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CppnMutationConfig {
    /// Roulette weight of perturbing the weights.
    pub perturb_weights: f64,
    /// Roulette weight of adding a link.
    pub add_link: f64,
    /// Roulette weight of changing a hidden node's activation.
    pub change_activation: f64,
    /// Roulette weight of removing a link.
    pub remove_link: f64,
    /// Roulette weight of adding a node.
    pub add_node: f64,
    /// Probability that a perturbed link's weight is replaced rather than shifted.
    pub weight_replace_rate: f64,
    /// A replaced (or new) weight is drawn from U(-r, r).
    pub weight_replace_range: f64,
    /// A shifted weight moves by U(-s, s).
    pub weight_shift_range: f64,
    /// Weights are clamped to [-limit, limit].
    pub weight_limit: f64,
    /// Mutations applied to the all-zero initial genome.
    pub initial_mutations: u32,
}

impl Default for CppnMutationConfig {
    fn default() -> Self {
        CppnMutationConfig {
            perturb_weights: 0.90,
            add_link: 0.08,
            change_activation: 0.03,
            remove_link: 0.02,
            add_node: 0.01,
            weight_replace_rate: 0.2,
            weight_replace_range: 1.0,
            weight_shift_range: 0.2,
            weight_limit: 8.0,
            initial_mutations: 10,
        }
    }
}

impl CppnMutationConfig {
    /// Checks the ranges, naming the offending key.
    pub fn validate(&self) -> Result<(), String> {
        let weights = [
            ("perturb_weights", self.perturb_weights),
            ("add_link", self.add_link),
            ("change_activation", self.change_activation),
            ("remove_link", self.remove_link),
            ("add_node", self.add_node),
        ];
        for (k, v) in weights {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "{k} = {v}: a roulette weight must be finite and >= 0"
                ));
            }
        }
        if self.perturb_weights <= 0.0 {
            // Perturbation is the one mutation that is always possible: the roulette must be
            // able to fall back on it.
            return Err("perturb_weights must be > 0".into());
        }
        if !(0.0..=1.0).contains(&self.weight_replace_rate) {
            return Err(format!(
                "weight_replace_rate = {} must be from 0 to 1",
                self.weight_replace_rate
            ));
        }
        for (k, v) in [
            ("weight_replace_range", self.weight_replace_range),
            ("weight_shift_range", self.weight_shift_range),
            ("weight_limit", self.weight_limit),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{k} = {v} must be finite and > 0"));
            }
        }
        Ok(())
    }
}

/// The kinds of CPPN mutation, in roulette order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MutationKind {
    /// Perturb or replace every link weight.
    PerturbWeights,
    /// Add a feed-forward link.
    AddLink,
    /// Change one hidden node's activation.
    ChangeActivation,
    /// Remove one link (never the last).
    RemoveLink,
    /// Split a link with a new hidden node.
    AddNode,
}

/// Run-wide innovation numbers: the same (from, to) link always gets the same number, and
/// splitting the same link gives the same node ids, so crossover aligns genes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "TrackerForm", into = "TrackerForm")]
pub struct InnovationTracker {
    next_innovation: u64,
    next_node: u32,
    links: BTreeMap<(u32, u32), u64>,
    splits: BTreeMap<u64, Vec<u32>>,
}

#[derive(Serialize, Deserialize)]
struct TrackerForm {
    next_innovation: u64,
    next_node: u32,
    /// (from, to, innovation)
    links: Vec<(u32, u32, u64)>,
    /// (split link innovation, node ids)
    splits: Vec<(u64, Vec<u32>)>,
}

impl From<InnovationTracker> for TrackerForm {
    fn from(t: InnovationTracker) -> Self {
        TrackerForm {
            next_innovation: t.next_innovation,
            next_node: t.next_node,
            links: t.links.into_iter().map(|((f, to), i)| (f, to, i)).collect(),
            splits: t.splits.into_iter().collect(),
        }
    }
}

impl TryFrom<TrackerForm> for InnovationTracker {
    type Error = String;
    fn try_from(f: TrackerForm) -> Result<Self, String> {
        let mut links = BTreeMap::new();
        for (from, to, i) in f.links {
            if i >= f.next_innovation {
                return Err(format!("innovation {i} is not below next_innovation"));
            }
            if links.insert((from, to), i).is_some() {
                return Err(format!("link ({from}, {to}) is listed twice"));
            }
        }
        for (_, nodes) in &f.splits {
            if nodes.iter().any(|&n| n >= f.next_node || n < FIRST_HIDDEN) {
                return Err("a split node id is out of range".into());
            }
        }
        Ok(InnovationTracker {
            next_innovation: f.next_innovation,
            next_node: f.next_node,
            links,
            splits: f.splits.into_iter().collect(),
        })
    }
}

impl Default for InnovationTracker {
    fn default() -> Self {
        InnovationTracker::new()
    }
}

impl InnovationTracker {
    /// A fresh tracker. The initial genome's input-to-output links get innovations 0..25 in
    /// (input, output) order, the same in every run.
    pub fn new() -> InnovationTracker {
        let mut t = InnovationTracker {
            next_innovation: 0,
            next_node: FIRST_HIDDEN,
            links: BTreeMap::new(),
            splits: BTreeMap::new(),
        };
        for i in 0..NUM_INPUTS {
            for o in NUM_INPUTS..FIRST_HIDDEN {
                t.link(i, o);
            }
        }
        t
    }

    /// The innovation number of the link (from, to), allocating one if it is new.
    pub fn link(&mut self, from: u32, to: u32) -> u64 {
        if let Some(&i) = self.links.get(&(from, to)) {
            return i;
        }
        let i = self.next_innovation;
        self.next_innovation += 1;
        self.links.insert((from, to), i);
        i
    }

    /// The node id for splitting link `innovation` in a genome that already holds `taken`.
    fn split_node(&mut self, innovation: u64, taken: &BTreeSet<u32>) -> u32 {
        let ids = self.splits.entry(innovation).or_default();
        if let Some(&id) = ids.iter().find(|id| !taken.contains(id)) {
            return id;
        }
        let id = self.next_node;
        self.next_node += 1;
        ids.push(id);
        id
    }

    /// Innovation numbers handed out so far.
    pub fn innovations(&self) -> u64 {
        self.next_innovation
    }
}

/// A CPPN genome.
#[derive(Debug, Clone, PartialEq)]
pub struct CppnGenome {
    nodes: Vec<NodeGene>,
    links: Vec<LinkGene>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GenomeForm {
    format: u32,
    nodes: Vec<NodeGene>,
    links: Vec<LinkGene>,
}

impl Serialize for CppnGenome {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        GenomeForm {
            format: GENOME_FORMAT,
            nodes: self.nodes.clone(),
            links: self.links.clone(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for CppnGenome {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<CppnGenome, D::Error> {
        let form = GenomeForm::deserialize(d)?;
        if form.format != GENOME_FORMAT {
            return Err(serde::de::Error::custom(GenomeError::Format {
                found: form.format,
            }));
        }
        CppnGenome::from_parts(form.nodes, form.links).map_err(serde::de::Error::custom)
    }
}

impl CppnGenome {
    /// Every input linked to every output with weight 0, no hidden nodes.
    pub fn initial(tracker: &mut InnovationTracker) -> CppnGenome {
        let mut nodes = Vec::new();
        for id in 0..NUM_INPUTS {
            nodes.push(NodeGene {
                id,
                role: NodeRole::Input,
                activation: Activation::Identity,
            });
        }
        for id in NUM_INPUTS..FIRST_HIDDEN {
            nodes.push(NodeGene {
                id,
                role: NodeRole::Output,
                activation: Activation::Tanh,
            });
        }
        let mut links = Vec::new();
        for from in 0..NUM_INPUTS {
            for to in NUM_INPUTS..FIRST_HIDDEN {
                links.push(LinkGene {
                    innovation: tracker.link(from, to),
                    from,
                    to,
                    weight: 0.0,
                });
            }
        }
        CppnGenome { nodes, links }
    }

    /// The initial genome after `config.initial_mutations` random mutations.
    pub fn random<R: Rng + ?Sized>(
        tracker: &mut InnovationTracker,
        config: &CppnMutationConfig,
        rng: &mut R,
    ) -> CppnGenome {
        let mut g = CppnGenome::initial(tracker);
        for _ in 0..config.initial_mutations {
            g.mutate(tracker, config, rng);
        }
        g
    }

    /// Builds a genome from genes, checking every structural rule.
    pub fn from_parts(
        mut nodes: Vec<NodeGene>,
        mut links: Vec<LinkGene>,
    ) -> Result<CppnGenome, GenomeError> {
        let bad = |m: String| Err(GenomeError::Invalid(m));
        nodes.sort_by_key(|n| n.id);
        links.sort_by_key(|l| l.innovation);
        for w in nodes.windows(2) {
            if w[0].id == w[1].id {
                return bad(format!("node {} is listed twice", w[0].id));
            }
        }
        for id in 0..FIRST_HIDDEN {
            let expected = if id < NUM_INPUTS {
                NodeRole::Input
            } else {
                NodeRole::Output
            };
            match nodes.get(id as usize) {
                Some(n) if n.id == id && n.role == expected => {}
                _ => return bad(format!("node {id} must be an {expected:?} node")),
            }
        }
        for n in &nodes[FIRST_HIDDEN as usize..] {
            if n.role != NodeRole::Hidden {
                return bad(format!(
                    "node {} must be hidden (ids from {FIRST_HIDDEN})",
                    n.id
                ));
            }
        }
        let role = |id: u32| {
            nodes
                .binary_search_by_key(&id, |n| n.id)
                .ok()
                .map(|i| nodes[i].role)
        };
        let mut pairs = BTreeSet::new();
        for (i, l) in links.iter().enumerate() {
            if i > 0 && links[i - 1].innovation == l.innovation {
                return bad(format!("innovation {} is used twice", l.innovation));
            }
            if !l.weight.is_finite() {
                return bad(format!("link {} has a non-finite weight", l.innovation));
            }
            match (role(l.from), role(l.to)) {
                (None, _) | (_, None) => {
                    return bad(format!("link {} names a missing node", l.innovation));
                }
                (Some(NodeRole::Output), _) => {
                    return bad(format!("link {} leaves an output node", l.innovation));
                }
                (_, Some(NodeRole::Input)) => {
                    return bad(format!("link {} enters an input node", l.innovation));
                }
                _ => {}
            }
            if l.from == l.to || !pairs.insert((l.from, l.to)) {
                return bad(format!(
                    "link {} ({} -> {}) is a loop or a duplicate",
                    l.innovation, l.from, l.to
                ));
            }
        }
        let g = CppnGenome { nodes, links };
        if g.topological_order().is_none() {
            return bad("the network has a cycle".into());
        }
        Ok(g)
    }

    /// Reads the JSON form.
    pub fn from_json_str(text: &str) -> Result<CppnGenome, GenomeError> {
        serde_json::from_str(text).map_err(|e| GenomeError::Unreadable(e.to_string()))
    }

    /// The node genes, by id.
    pub fn nodes(&self) -> &[NodeGene] {
        &self.nodes
    }

    /// The link genes, by innovation.
    pub fn links(&self) -> &[LinkGene] {
        &self.links
    }

    fn has_link(&self, from: u32, to: u32) -> bool {
        self.links.iter().any(|l| l.from == from && l.to == to)
    }

    /// True when a path of links leads from `a` to `b` (or a == b).
    fn reaches(&self, a: u32, b: u32) -> bool {
        let mut stack = vec![a];
        let mut seen = BTreeSet::new();
        while let Some(n) = stack.pop() {
            if n == b {
                return true;
            }
            if seen.insert(n) {
                stack.extend(self.links.iter().filter(|l| l.from == n).map(|l| l.to));
            }
        }
        false
    }

    /// Node ids in a topological order (Kahn, smallest id first), or None if there is a cycle.
    fn topological_order(&self) -> Option<Vec<u32>> {
        let mut indegree: BTreeMap<u32, usize> = self.nodes.iter().map(|n| (n.id, 0)).collect();
        for l in &self.links {
            *indegree.get_mut(&l.to)? += 1;
        }
        let mut ready: BTreeSet<u32> = indegree
            .iter()
            .filter(|(_, d)| **d == 0)
            .map(|(id, _)| *id)
            .collect();
        let mut order = Vec::with_capacity(self.nodes.len());
        while let Some(n) = ready.pop_first() {
            order.push(n);
            for l in self.links.iter().filter(|l| l.from == n) {
                let d = indegree.get_mut(&l.to)?;
                *d -= 1;
                if *d == 0 {
                    ready.insert(l.to);
                }
            }
        }
        (order.len() == self.nodes.len()).then_some(order)
    }

    /// Applies one mutation drawn by the roulette; a mutation that is impossible for this
    /// genome is redrawn. Returns the kind applied.
    pub fn mutate<R: Rng + ?Sized>(
        &mut self,
        tracker: &mut InnovationTracker,
        config: &CppnMutationConfig,
        rng: &mut R,
    ) -> MutationKind {
        let wheel = [
            (MutationKind::PerturbWeights, config.perturb_weights),
            (MutationKind::AddLink, config.add_link),
            (MutationKind::ChangeActivation, config.change_activation),
            (MutationKind::RemoveLink, config.remove_link),
            (MutationKind::AddNode, config.add_node),
        ];
        let total: f64 = wheel.iter().map(|(_, w)| w).sum();
        loop {
            let mut ball = uniform_in(rng, 0.0, total);
            let mut kind = MutationKind::PerturbWeights;
            for (k, w) in wheel {
                if ball < w {
                    kind = k;
                    break;
                }
                ball -= w;
            }
            if self.apply(kind, tracker, config, rng) {
                return kind;
            }
        }
    }

    /// Applies one mutation of the given kind; false (and the genome unchanged) when it is
    /// impossible here.
    pub fn apply<R: Rng + ?Sized>(
        &mut self,
        kind: MutationKind,
        tracker: &mut InnovationTracker,
        config: &CppnMutationConfig,
        rng: &mut R,
    ) -> bool {
        match kind {
            MutationKind::PerturbWeights => {
                if self.links.is_empty() {
                    return false;
                }
                for l in &mut self.links {
                    let w = if chance(rng, config.weight_replace_rate) {
                        uniform_in(
                            rng,
                            -config.weight_replace_range,
                            config.weight_replace_range,
                        )
                    } else {
                        l.weight
                            + uniform_in(rng, -config.weight_shift_range, config.weight_shift_range)
                    };
                    l.weight = w.clamp(-config.weight_limit, config.weight_limit);
                }
                true
            }
            MutationKind::AddLink => {
                let mut candidates = Vec::new();
                for from in self.nodes.iter().filter(|n| n.role != NodeRole::Output) {
                    for to in self.nodes.iter().filter(|n| n.role != NodeRole::Input) {
                        if from.id != to.id
                            && !self.has_link(from.id, to.id)
                            && !self.reaches(to.id, from.id)
                        {
                            candidates.push((from.id, to.id));
                        }
                    }
                }
                if candidates.is_empty() {
                    return false;
                }
                let (from, to) = candidates[below(rng, candidates.len())];
                // The spec does not say how a new link's weight is drawn: it is drawn like a
                // replaced weight, U(-1, 1).
                let weight = uniform_in(
                    rng,
                    -config.weight_replace_range,
                    config.weight_replace_range,
                );
                self.insert_link(LinkGene {
                    innovation: tracker.link(from, to),
                    from,
                    to,
                    weight,
                });
                true
            }
            MutationKind::ChangeActivation => {
                let hidden: Vec<usize> = (0..self.nodes.len())
                    .filter(|&i| self.nodes[i].role == NodeRole::Hidden)
                    .collect();
                if hidden.is_empty() {
                    return false;
                }
                let i = hidden[below(rng, hidden.len())];
                let current = self.nodes[i].activation;
                // A change must change something: draw among the other four.
                let others: Vec<Activation> = Activation::HIDDEN
                    .into_iter()
                    .filter(|a| *a != current)
                    .collect();
                self.nodes[i].activation = others[below(rng, others.len())];
                true
            }
            MutationKind::RemoveLink => {
                if self.links.len() <= 1 {
                    return false;
                }
                let i = below(rng, self.links.len());
                self.links.remove(i);
                true
            }
            MutationKind::AddNode => {
                if self.links.is_empty() {
                    return false;
                }
                let old = self.links.remove(below(rng, self.links.len()));
                let taken: BTreeSet<u32> = self.nodes.iter().map(|n| n.id).collect();
                let id = tracker.split_node(old.innovation, &taken);
                let activation = Activation::HIDDEN[below(rng, Activation::HIDDEN.len())];
                let at = self.nodes.partition_point(|n| n.id < id);
                self.nodes.insert(
                    at,
                    NodeGene {
                        id,
                        role: NodeRole::Hidden,
                        activation,
                    },
                );
                self.insert_link(LinkGene {
                    innovation: tracker.link(old.from, id),
                    from: old.from,
                    to: id,
                    weight: 1.0,
                });
                self.insert_link(LinkGene {
                    innovation: tracker.link(id, old.to),
                    from: id,
                    to: old.to,
                    weight: old.weight,
                });
                true
            }
        }
    }

    fn insert_link(&mut self, link: LinkGene) {
        let at = self
            .links
            .partition_point(|l| l.innovation < link.innovation);
        self.links.insert(at, link);
    }

    /// NEAT crossover aligned by innovation number: matching genes from either parent at
    /// random, disjoint and excess genes from the fitter parent (`self` on a tie). The child
    /// has the fitter parent's structure, so it is feed-forward whenever that parent is.
    pub fn crossover<R: Rng + ?Sized>(
        &self,
        self_fitness: f64,
        other: &CppnGenome,
        other_fitness: f64,
        rng: &mut R,
    ) -> CppnGenome {
        let (fit, weak) = if other_fitness > self_fitness {
            (other, self)
        } else {
            (self, other)
        };
        let links = fit
            .links
            .iter()
            .map(|l| {
                match weak
                    .links
                    .binary_search_by_key(&l.innovation, |w| w.innovation)
                {
                    Ok(j) if chance(rng, 0.5) => LinkGene {
                        weight: weak.links[j].weight,
                        ..*l
                    },
                    _ => *l,
                }
            })
            .collect();
        let nodes = fit
            .nodes
            .iter()
            .map(|n| {
                if n.role != NodeRole::Hidden {
                    return *n;
                }
                match weak.nodes.binary_search_by_key(&n.id, |w| w.id) {
                    Ok(j) if chance(rng, 0.5) => NodeGene {
                        activation: weak.nodes[j].activation,
                        ..*n
                    },
                    _ => *n,
                }
            })
            .collect();
        CppnGenome { nodes, links }
    }

    /// Orders the network for evaluation.
    pub fn compile(&self) -> CompiledCppn {
        let order = self
            .topological_order()
            .expect("a CppnGenome is acyclic by construction");
        let index: BTreeMap<u32, usize> =
            order.iter().enumerate().map(|(i, id)| (*id, i)).collect();
        let mut incoming = vec![Vec::new(); order.len()];
        for l in &self.links {
            incoming[index[&l.to]].push((index[&l.from], l.weight));
        }
        let activation = order
            .iter()
            .map(|id| {
                self.nodes[self.nodes.binary_search_by_key(id, |n| n.id).unwrap_or(0)].activation
            })
            .collect();
        CompiledCppn {
            input_slot: (0..NUM_INPUTS).map(|id| index[&id]).collect(),
            output_slot: (NUM_INPUTS..FIRST_HIDDEN).map(|id| index[&id]).collect(),
            activation,
            incoming,
        }
    }
}

/// A genome in topological order, ready to evaluate.
#[derive(Debug, Clone)]
pub struct CompiledCppn {
    input_slot: Vec<usize>,
    output_slot: Vec<usize>,
    activation: Vec<Activation>,
    incoming: Vec<Vec<(usize, f64)>>,
}

impl CompiledCppn {
    /// Evaluates the network: inputs (x, y, z, depth, bias), outputs (brick, hinge, empty,
    /// rotate-0, rotate-90). Inputs pass unchanged; every other node applies its activation
    /// to the weighted sum of its in-links.
    pub fn evaluate(&self, inputs: [f64; NUM_INPUTS as usize]) -> [f64; NUM_OUTPUTS as usize] {
        let mut value = vec![0.0; self.activation.len()];
        let mut is_input = vec![false; self.activation.len()];
        for (k, &slot) in self.input_slot.iter().enumerate() {
            value[slot] = inputs[k];
            is_input[slot] = true;
        }
        for i in 0..value.len() {
            if is_input[i] {
                continue;
            }
            let sum: f64 = self.incoming[i].iter().map(|&(j, w)| w * value[j]).sum();
            value[i] = self.activation[i].apply(sum);
        }
        let mut out = [0.0; NUM_OUTPUTS as usize];
        for (k, &slot) in self.output_slot.iter().enumerate() {
            out[k] = value[slot];
        }
        out
    }
}
