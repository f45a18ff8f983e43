//! One evaluation job end to end: determinism (twice, in two threads at once), the golden
//! fixture that pins the science's exact bits, invalid input, and the MJCF export.

use coevo_common::SCIENCE_VERSION;
use coevo_common::body::BodyTree;
use coevo_common::config::EvalConfig;
use coevo_common::develop::QueryMechanism;
use coevo_common::evaluate::{
    EpisodeRunner, EvalError, Job, JobResult, evaluate, evaluate_tree, evaluate_with,
};
use coevo_common::genotype::BodyGenotype;
use coevo_common::genotype::brain::BrainGenotype;
use coevo_common::genotype::cppn::{CppnMutationConfig, InnovationTracker};
use coevo_common::mjcf::to_mjcf;
use coevo_common::rng::{Purpose, Seed, StreamId, stream};
use coevo_common::scene::{CollisionShapes, Layout};
use coevo_common::simulate::Episode;

/// The random initial genotypes of `individual` under run seed `seed`, as a job with `config`
/// (job seed 99, learning).
fn random_job(
    tracker: &mut InnovationTracker,
    seed: u64,
    individual: u64,
    query: QueryMechanism,
    config: &EvalConfig,
) -> Job {
    let id = |purpose| StreamId {
        purpose,
        generation: 0,
        individual,
    };
    Job {
        body: BodyGenotype::random(
            tracker,
            &CppnMutationConfig::default(),
            &mut stream(Seed(seed), id(Purpose::InitialBody)),
        ),
        brain: BrainGenotype::random(&mut stream(Seed(seed), id(Purpose::InitialBrain))),
        query,
        config: config.clone(),
        seed: 99,
        learn: true,
    }
}

/// A small job: the first random genotype of seed 3 with at least two hinges under BFS, 5 s
/// episodes, one RevDE iteration (40 simulations).
fn small_job() -> Job {
    let mut tracker = InnovationTracker::new();
    let mut config = EvalConfig::default();
    config.task.sim_seconds = 5.0;
    config.learning.iterations = 1;
    (0..)
        .map(|individual| random_job(&mut tracker, 3, individual, QueryMechanism::Bfs, &config))
        .find(|job| {
            let tree = coevo_common::develop::develop(&job.body, job.query, &job.config.develop);
            coevo_common::measures::measure(&tree, 10).unwrap().h >= 2
        })
        .unwrap()
}

fn bits(r: &JobResult) -> (u64, u64, Vec<u64>) {
    (
        r.pre_fitness.to_bits(),
        r.post_fitness.to_bits(),
        r.learned_weights.iter().map(|w| w.to_bits()).collect(),
    )
}

#[test]
fn the_same_job_gives_the_same_bits_twice_and_in_two_threads() {
    let job = small_job();
    let a = evaluate(&job).unwrap();
    let b = evaluate(&job).unwrap();
    assert_eq!(a, b);
    let (x, y) = std::thread::scope(|s| {
        let x = s.spawn(|| evaluate(&job).unwrap());
        let y = s.spawn(|| evaluate(&job).unwrap());
        (x.join().unwrap(), y.join().unwrap())
    });
    assert_eq!(bits(&x), bits(&a));
    assert_eq!(bits(&y), bits(&a));
    assert_eq!(a.simulations, 40);
    assert_eq!(a.physics_steps, 40 * job.config.steps());
    assert_eq!(a.learning_curve.len(), 2);
    assert!(a.post_fitness >= a.pre_fitness);
    assert_eq!(a.science_version, SCIENCE_VERSION);
}

/// Runs a batch backwards, every episode on a thread of its own: what any runner may do.
struct BackwardsOnThreads;

impl EpisodeRunner for BackwardsOnThreads {
    fn run_all(&self, n: usize, run: &(dyn Fn(usize) -> Episode + Sync)) -> Vec<Episode> {
        let mut out: Vec<Option<Episode>> = vec![None; n];
        std::thread::scope(|s| {
            let started: Vec<_> = (0..n).rev().map(|i| (i, s.spawn(move || run(i)))).collect();
            for (i, h) in started {
                out[i] = Some(h.join().unwrap());
            }
        });
        out.into_iter().map(Option::unwrap).collect()
    }
}

/// A job's RevDE batches may run on any threads in any order (the worker lends idle threads
/// to them): the result is the same, every field, bit for bit.
#[test]
fn any_episode_runner_gives_the_same_result() {
    let job = small_job();
    let one = evaluate(&job).unwrap();
    let many = evaluate_with(&job, &BackwardsOnThreads).unwrap();
    assert_eq!(bits(&many), bits(&one));
    assert_eq!(many, one);
}

#[test]
fn the_job_round_trips_through_json() {
    let job = small_job();
    let text = serde_json::to_string(&job).unwrap();
    let back: Job = serde_json::from_str(&text).unwrap();
    assert_eq!(back, job);
}

/// What the coordinator relies on when it sends a worker only the brain rows a body uses: the
/// job with every other row zeroed gives the same result, bit for bit, learning included.
#[test]
fn only_the_brain_rows_of_the_body_matter() {
    let job = small_job();
    let rows = job.brain_rows().unwrap();
    assert!(!rows.is_empty() && rows.len() < 20, "rows {rows:?}");
    let mut sparse = job.clone();
    sparse.brain =
        BrainGenotype::from_rows_le_bytes(&rows, &job.brain.rows_to_le_bytes(&rows)).unwrap();
    assert_ne!(sparse.brain, job.brain);
    let (full, only) = (evaluate(&job).unwrap(), evaluate(&sparse).unwrap());
    assert_eq!(bits(&only), bits(&full));
    assert_eq!(only.learning_curve, full.learning_curve);
    // The Lamarckian write-back from the whole inherited brain gives the same learned brain.
    let mut restored = only.clone();
    restored.restore_learned_brain(&job.brain);
    assert_eq!(restored.learned_brain, full.learned_brain);
    // A body without hinges reads no row.
    let mut bare = job.clone();
    bare.config.develop.max_modules = 1;
    assert_eq!(bare.brain_rows(), Some(vec![]));
    // And so for many bodies of both query mechanisms (3-D ones, and hinges in the core's
    // column with its row 220, among them): the inherited brain's simulation is the same.
    let mut tracker = InnovationTracker::new();
    let (mut compared, mut rows_seen) = (0, std::collections::BTreeSet::new());
    let mut config = job.config.clone();
    config.task.sim_seconds = 2.0;
    for individual in 0..60 {
        let query = if individual % 2 == 0 {
            QueryMechanism::Bfs
        } else {
            QueryMechanism::Random
        };
        let mut whole = random_job(&mut tracker, 5, individual, query, &config);
        whole.learn = false;
        let Some(rows) = whole.brain_rows().filter(|r| !r.is_empty()) else {
            continue;
        };
        rows_seen.extend(rows.iter().copied());
        let mut sparse = whole.clone();
        sparse.brain =
            BrainGenotype::from_rows_le_bytes(&rows, &whole.brain.rows_to_le_bytes(&rows)).unwrap();
        let (a, b) = (evaluate(&whole).unwrap(), evaluate(&sparse).unwrap());
        assert_eq!(bits(&a), bits(&b), "individual {individual}");
        compared += 1;
    }
    assert!(compared >= 20, "only {compared} bodies with hinges");
    assert!(rows_seen.len() >= 10, "rows {rows_seen:?}");
}

/// Pins the exact result of one job. If this fails after a change that was meant to alter the
/// science, bump SCIENCE_VERSION and update the numbers; otherwise the change is a bug.
#[test]
fn golden_job() {
    let r = evaluate(&small_job()).unwrap();
    let (pre, post, weights) = bits(&r);
    let digest = weights.iter().fold(0u64, |h, w| h.rotate_left(7) ^ w);
    // What to paste below when a science version changes these on purpose.
    eprintln!(
        "golden: pre {} ({pre:#x}), post {} ({post:#x}), weights digest {digest:#x}",
        r.pre_fitness, r.post_fitness
    );
    // Version 5: the study's model (armature 0.002, no hidden multibody damping) at 120 Hz
    // (docs/science.md sections 10 and 11).
    // Version 4: 40 Hz physics and a half-space ground (docs/science.md section 10).
    // Version 3: rapier's multibody arithmetic in another order (vendor/rapier3d/PATCHES.md).
    // (Version 2, a hinge in the core's column taking row 220, changed no 2-D body: this job's
    // numbers were version 1's.)
    assert_eq!(SCIENCE_VERSION, 5);
    assert_eq!(pre, GOLDEN_PRE, "pre-learning fitness {}", r.pre_fitness);
    assert_eq!(
        post, GOLDEN_POST,
        "post-learning fitness {}",
        r.post_fitness
    );
    assert_eq!(digest, GOLDEN_WEIGHTS);
}

// Version 5: -0.010768729325940408 and 0.017213135587483365 (version 4: -0.011295248814567742
// and 0.026066052772975162, another candidate learned; version 3: -0.008267322117207977 and
// 0.020016836199117587; version 2: -0.008260579380000545 and 0.020016990626211352, the same
// candidate as version 3's).
const GOLDEN_PRE: u64 = 0xbf860dea6231f37a;
const GOLDEN_POST: u64 = 0x3f91a051f9a3b0fa;
const GOLDEN_WEIGHTS: u64 = 0xe1c8fd94b9ffcf6d;

#[test]
fn invalid_jobs_get_clear_errors() {
    // A corrupt genome never becomes a job.
    let job = small_job();
    let mut value = serde_json::to_value(&job).unwrap();
    value["body"]["cppn"]["links"][0]["to"] = serde_json::json!(0);
    let e = serde_json::from_value::<Job>(value).unwrap_err();
    assert!(e.to_string().contains("enters an input"), "{e}");
    let mut value = serde_json::to_value(&job).unwrap();
    value["brain"]["weights"] = serde_json::json!([1.0]);
    assert!(serde_json::from_value::<Job>(value).is_err());

    // A tree over the limit.
    let big = BodyTree::from_json_str(
        r#"{"type":"core","children":{"front":{"type":"hinge","children":{"attachment":{"type":"hinge","children":{"attachment":{"type":"hinge"}}}}}}}"#,
    )
    .unwrap();
    let mut config = EvalConfig::default();
    config.develop.max_modules = 3;
    let e = evaluate_tree(&big, &BrainGenotype::zeros(), &config, 0, false).unwrap_err();
    assert_eq!(
        e,
        EvalError::TooManyModules {
            modules: 4,
            limit: 3
        }
    );
    assert!(e.to_string().contains("4 modules, over the limit of 3"));

    // A bad configuration names its key.
    let mut job = small_job();
    job.config.physics.physics_hz = 44;
    let e = evaluate(&job).unwrap_err();
    assert!(e.to_string().contains("control.control_hz"), "{e}");
}

#[test]
fn mjcf_export_carries_the_bodies_joints_and_mass() {
    for json in [
        r#"{"type":"core","children":{"front":{"type":"hinge","children":{"attachment":{"type":"brick","children":{"front":{"type":"hinge","rotation":1}}}}},"left":{"type":"hinge","children":{"attachment":{"type":"brick"}}}}}"#,
        r#"{"type":"core","children":{"back":{"type":"brick","children":{"left":{"type":"hinge","rotation":1,"children":{"attachment":{"type":"brick","children":{"right":{"type":"hinge"}}}}}}}}}"#,
    ] {
        let tree = BodyTree::from_json_str(json).unwrap();
        for shapes in [CollisionShapes::Plate, CollisionShapes::Full] {
            let layout = Layout::of(&tree, shapes).unwrap();
            let xml = to_mjcf(&tree, shapes, &EvalConfig::default().physics).unwrap();
            let doc = roxmltree::Document::parse(&xml).expect("well-formed XML");
            let count = |tag: &str| doc.descendants().filter(|n| n.has_tag_name(tag)).count();
            assert_eq!(count("body"), layout.links.len());
            assert_eq!(count("freejoint"), 1);
            let hinges = doc
                .descendants()
                .filter(|n| n.has_tag_name("joint") && n.attribute("type") == Some("hinge"))
                .count();
            assert_eq!(hinges, layout.hinge_links.len());
            assert_eq!(count("general"), hinges);
            let mass: f64 = doc
                .descendants()
                .filter_map(|n| n.attribute("mass"))
                .map(|m| m.parse::<f64>().unwrap())
                .sum();
            assert!(
                (mass - layout.mass()).abs() < 1e-12,
                "{mass} vs {}",
                layout.mass()
            );
            let floor = doc
                .descendants()
                .find(|n| n.attribute("name") == Some("floor"));
            assert_eq!(floor.and_then(|f| f.attribute("type")), Some("plane"));
            let non_colliding = doc
                .descendants()
                .filter(|n| n.attribute("contype") == Some("0"))
                .count();
            let expected = layout
                .links
                .iter()
                .flat_map(|l| &l.parts)
                .filter(|p| !p.collides)
                .count();
            assert_eq!(non_colliding, expected);
        }
    }
}
