//! The 3-D replay page of a robot (`coevo replay --html`, the report's `replays/`): the robot
//! simulated again with its brain, the pose of every link recorded at 15 Hz or more and never
//! below the control rate (15 Hz is three times the control rate of the paper's settings),
//! written into one self-contained HTML page that draws
//! it with three.js (embedded: `assets/three/`, see its README) over a gridded ground with the
//! task's targets and the path of the core, with play and pause, a time slider, playback speed,
//! the simulated time, and a camera that orbits, zooms and can follow the robot. The page
//! loads nothing from the network; `PAGE.html?t=SECONDS` opens it paused at that time.

use crate::body_drawing::module_colour;
use coevo_common::body::{BodyTree, ModuleType};
use coevo_common::config::EvalConfig;
use coevo_common::genotype::brain::LayoutError;
use coevo_common::scene::Scene;
use coevo_common::scene::layout::PartKind;
use coevo_common::simulate::{Episode, Probe, Robot, simulate_with};
use serde::Serialize;
use std::path::PathBuf;

/// three.js r111 (Debian's build), embedded so a page needs nothing else.
const THREE_JS: &str = include_str!("../assets/three/three.min.js");
/// three.js's orbit camera control of the same release.
const ORBIT_CONTROLS_JS: &str = include_str!("../assets/three/OrbitControls.js");
/// The page's own script and markup.
const PAGE_TEMPLATE: &str = include_str!("replay_page.html");

/// The least pose rate of a recording (Hz).
pub const FRAME_HZ: u32 = 15;

/// Physics steps between two recorded poses: the largest divisor of both the control period
/// and the episode's steps (so frames fall on the control steps' grid and the last one on the
/// episode's end) that still gives [`FRAME_HZ`] frames a second, 1 at worst.
pub fn steps_per_frame(physics_hz: u32, control_hz: u32, steps: u64) -> u64 {
    fn gcd(a: u64, b: u64) -> u64 {
        if b == 0 { a } else { gcd(b, a % b) }
    }
    let control_every = u64::from(physics_hz / control_hz.max(1)).max(1);
    let grid = gcd(control_every, steps.max(1));
    (1..=grid)
        .rev()
        .find(|d| grid.is_multiple_of(*d) && u64::from(physics_hz) / d >= u64::from(FRAME_HZ))
        .unwrap_or(1)
}

/// One box of a link, in the link's frame.
#[derive(Debug, Clone, Serialize)]
pub struct LinkBox {
    /// Its link (layout order).
    pub link: usize,
    /// Its centre in the link frame (m).
    pub center: [f64; 3],
    /// Its axes in the link frame: the columns of its rotation.
    pub axes: [[f64; 3]; 3],
    /// Its full size along its axes (m).
    pub size: [f64; 3],
    /// Its fill, `#rrggbb`: the colours of `coevo body draw`.
    pub colour: String,
}

/// A robot's recorded motion and its scene.
#[derive(Debug, Clone, Serialize)]
pub struct Recording {
    /// The page's heading.
    pub title: String,
    /// Simulated seconds between two frames.
    pub frame_dt: f64,
    /// The recorded length (s): the episode's, unless its state stopped being finite.
    pub sim_seconds: f64,
    /// The links.
    pub links: usize,
    /// The boxes.
    pub boxes: Vec<LinkBox>,
    /// Per frame, per link: x, y, z in 0.1 mm and the quaternion x, y, z, w in 1/10000.
    pub frames: Vec<Vec<i32>>,
    /// The task's targets (x, y in m) and the distance that reaches one.
    pub targets: Vec<[f64; 2]>,
    /// The reach radius (m).
    pub reach_radius: f64,
    /// The fitness of this episode.
    pub fitness: f64,
}

fn hex(kind: ModuleType) -> String {
    let c = module_colour(kind);
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn frame(poses: &[([f64; 3], [f64; 4])]) -> Vec<i32> {
    let mut out = Vec::with_capacity(poses.len() * 7);
    for (p, q) in poses {
        out.extend(p.iter().map(|x| (x * 1.0e4).round() as i32));
        out.extend(q.iter().map(|x| (x * 1.0e4).round() as i32));
    }
    out
}

/// Why a replay page could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PageError {
    /// The body cannot be laid out.
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The page could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Simulates `tree` driven by `weights` (its brain layout's order) under `config`, recording
/// every link's pose; returns the recording and the episode (whose fitness the caller can
/// check against a stored one). A body without hinges is simulated standing still.
pub fn record(
    tree: &BodyTree,
    weights: &[f64],
    config: &EvalConfig,
    title: &str,
) -> Result<(Recording, Episode), PageError> {
    let robot = Robot::new(tree, config)?;
    let physics_hz = config.physics.physics_hz;
    let every = steps_per_frame(physics_hz, config.control.control_hz, config.steps());
    let mut frames = vec![frame(
        &Scene::new(&robot.layout, &config.physics).link_poses(),
    )];
    let weights = if robot.hinges() == 0 {
        &[][..]
    } else {
        weights
    };
    // A state that stops being finite ends the recording (the episode is then invalid).
    let mut finite = true;
    let episode = simulate_with(&robot, weights, config, Probe::default(), |step, scene| {
        if finite && (step + 1) % every == 0 {
            let poses = scene.link_poses();
            finite = poses
                .iter()
                .all(|(p, q)| p.iter().chain(q.iter()).all(|x| x.is_finite()));
            if finite {
                frames.push(frame(&poses));
            }
        }
    });
    let mut boxes = Vec::new();
    for (l, link) in robot.layout.links.iter().enumerate() {
        let r = link.rotation;
        for part in &link.parts {
            let d = [
                part.center[0] - link.origin[0],
                part.center[1] - link.origin[1],
                part.center[2] - link.origin[2],
            ];
            let local = |v: [f64; 3]| [dot(r[0], v), dot(r[1], v), dot(r[2], v)];
            let kind = match part.kind {
                PartKind::Core => ModuleType::Core,
                PartKind::Brick => ModuleType::Brick,
                PartKind::HingeFrame | PartKind::Servo1 | PartKind::Servo2 => ModuleType::Hinge,
            };
            boxes.push(LinkBox {
                link: l,
                center: local(d),
                axes: [
                    local(part.rotation[0]),
                    local(part.rotation[1]),
                    local(part.rotation[2]),
                ],
                size: part.half_extents.map(|h| 2.0 * h),
                colour: hex(kind),
            });
        }
    }
    let recording = Recording {
        title: title.to_string(),
        frame_dt: every as f64 / f64::from(physics_hz),
        sim_seconds: (frames.len() - 1) as f64 * every as f64 / f64::from(physics_hz),
        links: robot.layout.links.len(),
        boxes,
        frames,
        targets: config.task.targets.clone(),
        reach_radius: config.task.reach_radius,
        fitness: if robot.hinges() == 0 {
            0.0
        } else {
            episode.fitness
        },
    };
    Ok((recording, episode))
}

/// Escapes text for HTML.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The self-contained page of `recording`.
pub fn html(recording: &Recording) -> String {
    // JSON inside a <script> element: no "<" at all (a "</script" would end the element, a
    // "<!--" change how it ends); "<" can only be in strings, where \u003c means the same.
    let data = serde_json::to_string(recording)
        .expect("a recording is plain data")
        .replace('<', "\\u003c");
    PAGE_TEMPLATE
        .replace("{{TITLE}}", &escape(&recording.title))
        .replace("{{THREE_JS}}", THREE_JS)
        .replace("{{ORBIT_CONTROLS_JS}}", ORBIT_CONTROLS_JS)
        .replace("{{DATA}}", &data)
}

/// The heading of a stored individual's replay page.
pub fn page_title(run: i64, individual: u64, generation: u32, fitness: f64) -> String {
    format!("Run {run}, individual {individual} (generation {generation}), fitness {fitness:.3} m")
}

/// Records `tree` driven by `weights` and writes its replay page to `path`; returns the
/// page's size in bytes.
pub fn write_page(
    path: &std::path::Path,
    tree: &coevo_common::body::BodyTree,
    weights: &[f64],
    config: &coevo_common::config::EvalConfig,
    title: &str,
) -> Result<usize, PageError> {
    let (recording, _) = record(tree, weights, config, title)?;
    let page = html(&recording);
    std::fs::write(path, &page).map_err(|source| PageError::Write {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(page.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_come_at_15_hz_or_more_never_below_the_control_rate_and_end_on_the_last_step() {
        // Science version 4's 40 Hz physics, 5 Hz control: every 2 steps (20 Hz; 8 steps a control
        // period).
        assert_eq!(steps_per_frame(40, 5, 1600), 2);
        // The default 120 Hz: every 8 steps (15 Hz; 24 steps a control period).
        assert_eq!(steps_per_frame(120, 5, 4800), 8);
        // 45 Hz (science versions 1 to 3): every 3 steps.
        assert_eq!(steps_per_frame(45, 5, 1800), 3);
        // 240 Hz: every 16 steps (15 Hz).
        assert_eq!(steps_per_frame(240, 5, 9600), 16);
        // 100 Hz: 20 steps a control period; 5 divides it and 4000 (20 Hz).
        assert_eq!(steps_per_frame(100, 5, 4000), 5);
        // A control rate above 15 Hz: every control step.
        assert_eq!(steps_per_frame(45, 45, 1800), 1);
        // An episode whose steps share only 1 with the control period.
        assert_eq!(steps_per_frame(45, 5, 1801), 1);
    }

    /// The plus-shaped robot of `coevo bench` (`robots::PLUS_10` of the coordinator).
    const PLUS_10: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}}}"#;

    fn plus() -> BodyTree {
        BodyTree::from_json_str(PLUS_10).unwrap()
    }

    #[test]
    fn a_recording_has_every_link_at_every_frame_and_the_page_embeds_it_and_three_js() {
        let mut config = EvalConfig::default();
        config.task.sim_seconds = 2.0;
        let robot = Robot::new(&plus(), &config).unwrap();
        use coevo_common::genotype::brain::BrainGenotype;
        use coevo_common::rng::{Purpose, Seed, StreamId, stream};
        let id = StreamId {
            purpose: Purpose::InitialBrain,
            generation: 0,
            individual: 0,
        };
        let weights = robot
            .brain
            .extract(&BrainGenotype::random(&mut stream(Seed(1), id)));
        let (rec, episode) = record(&plus(), &weights, &config, "a </script> robot").unwrap();
        assert_eq!(rec.links, 6);
        // 2 s at 120 Hz, a frame every 8 steps, and the initial one.
        assert_eq!(rec.frames.len(), 31);
        assert!(rec.frames.iter().all(|f| f.len() == rec.links * 7));
        assert!((rec.frame_dt - 1.0 / 15.0).abs() < 1e-12);
        assert!((rec.sim_seconds - 2.0).abs() < 1e-9);
        // The core ends where the episode's last sample says.
        let last = rec.frames.last().unwrap();
        let end = episode.samples.last().unwrap().position;
        for k in 0..3 {
            assert!((f64::from(last[k]) / 1.0e4 - end[k]).abs() < 1e-4);
        }
        // Core, 4 bricks and 5 hinges of three boxes: 1 + 4 + 15 boxes.
        assert_eq!(rec.boxes.len(), 20);
        let page = html(&rec);
        assert!(page.contains("var REVISION=\"111\""));
        assert!(page.contains("THREE.OrbitControls"));
        assert!(page.contains("<title>a &lt;/script&gt; robot</title>"));
        for placeholder in [
            "{{TITLE}}",
            "{{THREE_JS}}",
            "{{ORBIT_CONTROLS_JS}}",
            "{{DATA}}",
        ] {
            assert!(!page.contains(placeholder), "{placeholder} left");
        }
        // The data cannot end its script element early.
        assert!(page.contains("a \\u003c/script> robot"));
    }
}
