//! The 3-D replay page in a real browser: Debian's Chromium, installed when it is missing (the
//! downloaded packages kept in `target/apt-archives/` for reruns on the same machine), opens a
//! page `coevo replay --html` wrote from a smoke run, headless with software WebGL
//! (SwiftShader), at `?t=0` and `?t=15`; the screenshots must show a drawn scene (many colours
//! where the 3-D view is, the robot's colours there) and the robot's core elsewhere at 15 s.
//! The page must weigh under 2 MB for a 40-s episode. No browser: the test fails saying why;
//! it never skips.

use coevo_tests::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Chromium: on the PATH, or installed from Debian's archive with apt (as root, which the
/// project's machines and CI are), the downloaded packages kept in `target/apt-archives/`.
fn chromium() -> PathBuf {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let found = |name: &str| {
        std::env::var_os("PATH").and_then(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join(name))
                .find(|p| p.is_file())
        })
    };
    if let Some(p) = found("chromium") {
        return p;
    }
    let target = bin_dir().parent().expect("target directory").to_path_buf();
    let archives = target.join("apt-archives");
    std::fs::create_dir_all(archives.join("partial")).expect("target/apt-archives");
    let install = |update: bool| {
        if update {
            let _ = Command::new("apt-get").args(["update", "-q"]).output();
        }
        Command::new("apt-get")
            .args(["install", "-y", "-q", "--no-install-recommends", "-o"])
            .arg(format!("Dir::Cache::archives={}", archives.display()))
            .arg("chromium")
            .env("DEBIAN_FRONTEND", "noninteractive")
            .output()
    };
    let said = |o: &std::io::Result<std::process::Output>| match o {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(String::from_utf8_lossy(&o.stderr).into_owned()),
        Err(e) => Some(format!("cannot run apt-get: {e}")),
    };
    // From the package lists there are; if that fails, again after `apt-get update`.
    if let Some(first) = said(&install(false))
        && let Some(second) = said(&install(true))
    {
        panic!(
            "cannot install Debian's chromium with apt-get (is Debian's archive reachable, are we \
             root?): first try: {first}; after apt-get update: {second}"
        );
    }
    found("chromium").expect("chromium installed but not on the PATH")
}

/// `coevo ARGS`, which must succeed; its standard output.
fn coevo_ok(args: &[&str]) -> Vec<u8> {
    let out = coevo(args);
    assert!(
        out.status.success(),
        "coevo {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// A screenshot of `page` (with `query`) in headless Chromium, as RGB rows.
fn screenshot(browser: &Path, page: &Path, query: &str, out: &Path) -> (u32, u32, Vec<u8>) {
    let url = format!("file://{}{query}", page.display());
    let profile = out.with_extension("profile");
    let log = out.with_extension("log");
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-dev-shm-usage",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--hide-scrollbars",
            "--no-first-run",
            "--window-size=960,640",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", out.display()))
        .arg(&url)
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).expect("the browser's log"))
        .spawn()
        .expect("run chromium");
    // A browser that hangs must not hold the test run: 90 s, then it is killed.
    let status = wait_exit(&mut child, std::time::Duration::from_secs(90));
    assert!(
        status.is_some_and(|s| s.success()) && out.exists(),
        "chromium did not take the screenshot of {url} ({status:?}): {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(out).expect("the screenshot"),
    ));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a PNG frame");
    let channels = info.color_type.samples();
    let rgb = buf[..info.buffer_size()]
        .chunks(channels)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, info.height, rgb)
}

/// The rows of the 3-D view between the page's text (the heading box at the top, the control
/// bar at the bottom).
fn view_rows(h: u32) -> std::ops::Range<u32> {
    130..h.saturating_sub(60)
}

/// The hue (degrees), saturation and value of a pixel.
fn hue_saturation(p: &[u8]) -> (f64, f64, f64) {
    let (r, g, b) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    let hue = if c == 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / c).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / c + 2.0)
    } else {
        60.0 * ((r - g) / c + 4.0)
    };
    (hue, if max == 0.0 { 0.0 } else { c / max }, max)
}

/// In the 3-D view: the pixels of any module colour (saturated, not the targets' green), and
/// those of the core's yellow (#f2c12e, shaded) with their centre.
fn robot_pixels(w: u32, h: u32, rgb: &[u8]) -> (usize, usize, [f64; 2]) {
    let (mut any, mut core, mut sx, mut sy) = (0usize, 0usize, 0.0, 0.0);
    for y in view_rows(h) {
        for x in 0..w {
            let i = ((y * w + x) * 3) as usize;
            let (hue, sat, value) = hue_saturation(&rgb[i..i + 3]);
            if sat > 0.35 && value > 50.0 && !(75.0..=165.0).contains(&hue) {
                any += 1;
            }
            if sat > 0.45 && value > 90.0 && (35.0..=60.0).contains(&hue) {
                core += 1;
                sx += f64::from(x);
                sy += f64::from(y);
            }
        }
    }
    (
        any,
        core,
        [sx / core.max(1) as f64, sy / core.max(1) as f64],
    )
}

/// The core's distance in the floor plane from t = 0 to t = `at`, from a 5-Hz trajectory CSV.
fn moved_by(trajectory: &str, at: f64) -> f64 {
    let rows: Vec<Vec<f64>> = trajectory
        .lines()
        .filter_map(|l| l.split(',').map(|v| v.parse().ok()).collect())
        .collect();
    let first = &rows[0];
    let then = rows
        .iter()
        .min_by(|a, b| (a[0] - at).abs().total_cmp(&(b[0] - at).abs()))
        .unwrap();
    (then[1] - first[1]).hypot(then[2] - first[2])
}

#[test]
fn a_replay_page_draws_the_robot_and_moves_it_in_headless_chromium() {
    let browser = chromium();
    let dir = tempfile::tempdir().unwrap();
    // A smoke run with 20-s episodes, so that the page has a 15th second.
    let config = dir.path().join("long-episodes.toml");
    std::fs::write(&config, "[task]\nsim_seconds = 20.0\n").unwrap();
    let db = dir.path().join("smoke.sqlite");
    coevo_ok(&[
        "run",
        "--preset",
        "smoke",
        "--seed",
        "3",
        "--config",
        config.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);

    // The individual (with hinges) whose core moved furthest by 15 s, from each one's
    // replayed trajectory: the page must show it elsewhere.
    let csv = export(&db);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (id, h) = (col("id"), col("h"));
    let trajectory = dir.path().join("trajectory.csv");
    let mut furthest = (0.0, String::new());
    for row in csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
    {
        if row[h] == "0" {
            continue;
        }
        coevo_ok(&[
            "replay",
            "--db",
            db.to_str().unwrap(),
            "--individual",
            row[id],
            "--trajectory",
            trajectory.to_str().unwrap(),
        ]);
        let moved = moved_by(&std::fs::read_to_string(&trajectory).unwrap(), 15.0);
        if moved > furthest.0 {
            furthest = (moved, row[id].to_string());
        }
    }
    let (moved_m, best) = furthest;
    assert!(
        moved_m > 0.05,
        "no robot of the smoke run moved 5 cm in 15 s ({moved_m} m): nothing to see"
    );
    let page = dir.path().join("replay.html");
    let out = coevo_ok(&[
        "replay",
        "--db",
        db.to_str().unwrap(),
        "--individual",
        &best,
        "--html",
        page.to_str().unwrap(),
    ]);
    let report: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let bytes = std::fs::metadata(&page).unwrap().len();
    assert_eq!(report["html_bytes"], bytes);
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        no_network_loads(&html),
        "the page loads something from the network"
    );

    let start = std::time::Instant::now();
    let (w0, h0, at0) = screenshot(&browser, &page, "?t=0", &dir.path().join("t0.png"));
    let (w15, h15, at15) = screenshot(&browser, &page, "?t=15", &dir.path().join("t15.png"));
    eprintln!(
        "two headless screenshots in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    assert_eq!((w0, h0), (w15, h15));
    for (name, rgb) in [("t=0", &at0), ("t=15", &at15)] {
        // Where the 3-D view is, not the text around it: a scene that WebGL did not draw is
        // one colour there.
        let rows = view_rows(h0);
        let view = &rgb[(rows.start * w0 * 3) as usize..(rows.end * w0 * 3) as usize];
        let mut colours: Vec<[u8; 3]> = view.chunks(3).map(|p| [p[0], p[1], p[2]]).collect();
        colours.sort_unstable();
        colours.dedup();
        assert!(
            colours.len() > 100,
            "the page at {name} is not drawn: {} colours",
            colours.len()
        );
    }
    let (any0, core0, c0) = robot_pixels(w0, h0, &at0);
    let (any15, core15, c15) = robot_pixels(w15, h15, &at15);
    assert!(
        any0 > 30 && any15 > 30 && core0 > 10 && core15 > 10,
        "no robot drawn: {any0} and {any15} module pixels, {core0} and {core15} of the core"
    );
    let moved = (c15[0] - c0[0]).hypot(c15[1] - c0[1]);
    eprintln!(
        "the core moved {moved_m:.3} m by 15 s; on the page its {core0} px at {c0:?} went to \
         {core15} px at {c15:?}: {moved:.1} px"
    );
    // The default camera frames about 3 m across 960 px: 5 cm or more is 10 px or more.
    assert!(
        moved > 5.0,
        "the robot is not elsewhere at 15 s: its core's pixels moved {moved:.1} px"
    );
}

/// True when every URL in the page is one that loads nothing: three.js carries a few in its
/// comments and strings (its licence, the WebGL extension registry), but the page has no
/// `src=` or `href=` that points at the network.
fn no_network_loads(html: &str) -> bool {
    ![
        "src=\"http",
        "href=\"http",
        "src='http",
        "href='http",
        "import(\"http",
    ]
    .iter()
    .any(|p| html.contains(p))
}

/// A 40-s episode's page weighs under 2 MB: the paper's episode length, the "+" robot.
#[test]
fn a_40_s_replay_page_weighs_under_2_mb() {
    let dir = tempfile::tempdir().unwrap();
    let tree = dir.path().join("plus.json");
    std::fs::write(&tree, PLUS_10).unwrap();
    let page = dir.path().join("plus.html");
    let out = coevo_ok(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--json",
        "--html",
        page.to_str().unwrap(),
    ]);
    let bytes = std::fs::metadata(&page).unwrap().len();
    let report: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(report["html_bytes"], bytes);
    eprintln!("a 40-s replay page: {bytes} bytes");
    assert!(bytes < 2_000_000, "{bytes} bytes");
    assert!(bytes > 850_000, "three.js is not embedded: {bytes} bytes");
}

/// The 10-module "+" of the reference vectors (5 hinges).
const PLUS_10: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}}}"#;
