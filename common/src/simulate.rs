//! One episode: the robot on the ground, its CPG at `control_hz` with zero-order hold between
//! control steps, the closed-loop steering, physics at `physics_hz`, the core's position
//! sampled at `sample_hz`. Counts steps, never reads a clock.

use crate::body::BodyTree;
use crate::config::EvalConfig;
use crate::controller::cpg::Cpg;
use crate::genotype::brain::{BrainLayout, LayoutError};
use crate::scene::Layout;
use crate::scene::world::{Sanity, Scene};
use crate::task::{Side, TargetTracker, fitness, steering};

/// A body ready to simulate: its physical layout, its brain layout and its hinges' sides.
#[derive(Debug, Clone)]
pub struct Robot {
    /// The body tree.
    pub tree: BodyTree,
    /// The boxes, links and joints.
    pub layout: Layout,
    /// Which brain weights it uses.
    pub brain: BrainLayout,
    /// Each hinge's side (canonical order), for steering.
    pub sides: Vec<Side>,
}

impl Robot {
    /// Prepares `tree` for simulation under `config`.
    pub fn new(tree: &BodyTree, config: &EvalConfig) -> Result<Robot, LayoutError> {
        let layout = Layout::of(tree, config.physics.collision_shapes)?;
        let brain = BrainLayout::of(tree)?;
        // At spawn the core is centred above the origin, unrotated: world y is the core
        // frame's lateral coordinate.
        let sides = layout.joints().map(|j| Side::of(j.anchor[1])).collect();
        Ok(Robot {
            tree: tree.clone(),
            layout,
            brain,
            sides,
        })
    }

    /// The number of hinges.
    pub fn hinges(&self) -> usize {
        self.sides.len()
    }
}

/// One position sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Simulated time (s).
    pub t: f64,
    /// The core's centre (m).
    pub position: [f64; 3],
    /// The core's heading (rad).
    pub yaw: f64,
}

/// What one episode produced.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The samples, t = 0 first and the final instant last.
    pub samples: Vec<Sample>,
    /// The fitness (0 when invalid).
    pub fitness: f64,
    /// Physics steps taken.
    pub steps: u64,
    /// True when the state became non-finite.
    pub invalid: bool,
    /// The worst sanity figures over every step, when tracked.
    pub sanity: Option<Sanity>,
    /// Every control step's servo targets (rad, one per hinge in brain order), when asked
    /// for ([`Probe::targets`]): what drives the same robot in another engine.
    pub targets: Vec<Vec<f64>>,
}

/// Options of an episode that do not change its result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Probe {
    /// Measure the sanity figures after every step (costs time).
    pub sanity: bool,
    /// Record every control step's servo targets.
    pub targets: bool,
}

/// A robot simulated again with given weights (see [`resimulate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Resimulation {
    /// The fitness, by the evaluation's rules: 0 for a body without hinges.
    pub fitness: f64,
    /// The core's displacement in the floor plane from the first sample to the last (m).
    pub displacement: f64,
    /// The hinges.
    pub hinges: usize,
    /// The episode (None for a body without hinges: it is never simulated).
    pub episode: Option<Episode>,
}

/// Simulates `tree` with `weights` (its brain layout's order) under `config` by the rules the
/// evaluation applies (a body without hinges has fitness 0 and is not simulated): the one way
/// `eval`, `bench`, `replay`, `fidelity`, the report's Fidelity section and the MuJoCo
/// cross-check re-simulate a robot, so a stored fitness is reproduced bit for bit under the
/// run's own configuration.
pub fn resimulate(
    tree: &BodyTree,
    weights: &[f64],
    config: &EvalConfig,
    probe: Probe,
) -> Result<Resimulation, LayoutError> {
    let robot = Robot::new(tree, config)?;
    Ok(resimulate_robot(&robot, weights, config, probe))
}

/// [`resimulate`] with the whole robot moved by `offset` (m) at spawn: a perturbation no
/// setting can be blamed for, whose effect on the fitness is the chaos floor of a fidelity
/// check (docs/science.md section 11). The steering sides are those of the unmoved robot.
pub fn resimulate_displaced(
    tree: &BodyTree,
    weights: &[f64],
    config: &EvalConfig,
    offset: [f64; 3],
) -> Result<Resimulation, LayoutError> {
    let mut robot = Robot::new(tree, config)?;
    robot.layout = robot.layout.translated(offset);
    Ok(resimulate_robot(&robot, weights, config, Probe::default()))
}

fn resimulate_robot(
    robot: &Robot,
    weights: &[f64],
    config: &EvalConfig,
    probe: Probe,
) -> Resimulation {
    if robot.hinges() == 0 {
        return Resimulation {
            fitness: 0.0,
            displacement: 0.0,
            hinges: 0,
            episode: None,
        };
    }
    let episode = simulate(robot, weights, config, probe);
    let first = episode.samples.first().map_or([0.0; 3], |s| s.position);
    let last = episode.samples.last().map_or([0.0; 3], |s| s.position);
    Resimulation {
        fitness: episode.fitness,
        displacement: (last[0] - first[0]).hypot(last[1] - first[1]),
        hinges: robot.hinges(),
        episode: Some(episode),
    }
}

/// Simulates `robot` driven by the weight vector `weights` (its brain layout's order).
pub fn simulate(robot: &Robot, weights: &[f64], config: &EvalConfig, probe: Probe) -> Episode {
    simulate_with(robot, weights, config, probe, |_, _| {})
}

/// [`simulate`], calling `observe(step, scene)` after every physics step.
pub fn simulate_with(
    robot: &Robot,
    weights: &[f64],
    config: &EvalConfig,
    probe: Probe,
    observe: impl FnMut(u64, &Scene),
) -> Episode {
    let control_dt = 1.0 / f64::from(config.control.control_hz);
    let range = config.physics.joint_range;
    let mut cpg = Cpg::new(&robot.brain, weights, config.control.cpg_initial_state);
    let mut outputs = vec![0.0; cpg.len()];
    let control = |scene: &Scene, tracker: &TargetTracker, targets: &mut [f64]| {
        cpg.outputs(&mut outputs);
        let p = scene.core_position();
        let damp = if config.control.steering {
            tracker.current().and_then(|t| {
                steering(
                    [p[0], p[1]],
                    tracker.waypoint(),
                    t,
                    config.control.steering_power,
                )
            })
        } else {
            None
        };
        for (i, target) in targets.iter_mut().enumerate() {
            let g = match damp {
                Some((side, g)) if robot.sides[i] == side => g,
                _ => 1.0,
            };
            *target = outputs[i] * range * g;
        }
        cpg.step(control_dt);
    };
    run_episode(robot, config, probe, control, observe)
}

/// Drives `robot` open loop: at control step k every hinge's servo target is `targets[k]`
/// (rad, one per hinge in brain order, as [`Episode::targets`] records them), the last row
/// held once they run out. No CPG and no steering: the same targets drive the same body in
/// another engine (`coevo eval --targets`, `tools/engine_cost.py`).
pub fn simulate_open_loop(
    robot: &Robot,
    targets: &[Vec<f64>],
    config: &EvalConfig,
    probe: Probe,
) -> Episode {
    let mut k = 0;
    let control = |_: &Scene, _: &TargetTracker, out: &mut [f64]| {
        if let Some(row) = targets.get(k).or(targets.last()) {
            for (o, t) in out.iter_mut().zip(row) {
                *o = *t;
            }
        }
        k += 1;
    };
    run_episode(robot, config, probe, control, |_, _| {})
}

/// The episode loop: `control(scene, tracker, targets)` sets the servo targets at every
/// control step, `observe(step, scene)` sees every physics step.
fn run_episode(
    robot: &Robot,
    config: &EvalConfig,
    probe: Probe,
    mut control: impl FnMut(&Scene, &TargetTracker, &mut [f64]),
    mut observe: impl FnMut(u64, &Scene),
) -> Episode {
    let physics_hz = u64::from(config.physics.physics_hz);
    let control_every = physics_hz / u64::from(config.control.control_hz);
    let sample_every = physics_hz / u64::from(config.task.sample_hz);
    let total = config.steps();

    let mut scene = Scene::new(&robot.layout, &config.physics);
    let mut targets = vec![0.0; robot.hinges()];
    let mut tracker = TargetTracker::new(&config.task);
    let mut samples = Vec::with_capacity((total / sample_every + 2) as usize);
    let mut sanity = probe.sanity.then(Sanity::default);
    let mut invalid = false;
    let mut steps = 0;
    let mut recorded = Vec::new();

    for step in 0..=total {
        if step % sample_every == 0 || step == total {
            if !scene.is_finite() {
                invalid = true;
                break;
            }
            let position = scene.core_position();
            samples.push(Sample {
                t: step as f64 / physics_hz as f64,
                position,
                yaw: scene.core_yaw(),
            });
            tracker.sample([position[0], position[1]]);
        }
        if step == total {
            break;
        }
        if step % control_every == 0 {
            control(&scene, &tracker, &mut targets);
            scene.set_targets(&targets);
            if probe.targets {
                recorded.push(targets.clone());
            }
        }
        scene.step();
        steps += 1;
        if let Some(s) = &mut sanity {
            *s = s.max(scene.sanity());
        }
        observe(step, &scene);
    }
    let points: Vec<[f64; 2]> = samples
        .iter()
        .map(|s| [s.position[0], s.position[1]])
        .collect();
    Episode {
        fitness: if invalid {
            0.0
        } else {
            fitness(&points, &config.task)
        },
        samples,
        steps,
        invalid,
        sanity,
        targets: recorded,
    }
}
