//! The 3-D replay page in a real browser: Debian's Chromium, installed when it is missing (its
//! packages cached in `target/apt-archives/`), opens a page `coevo replay --html` wrote from a
//! smoke run, headless with software WebGL (SwiftShader), at `?t=0` and `?t=15`; the
//! screenshots must show a drawn scene (not one colour, the robot's colours present) and the
//! robot elsewhere at 15 s. The page must weigh under 2 MB for a 40-s episode. No browser: the
//! test fails saying why; it never skips.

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
    let first = install(false);
    let ok =
        |o: &std::io::Result<std::process::Output>| o.as_ref().is_ok_and(|o| o.status.success());
    let out = if ok(&first) { first } else { install(true) };
    match &out {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "cannot install Debian's chromium with apt-get (is Debian's archive reachable, are we \
             root?): {}",
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!("cannot run apt-get to install chromium: {e}"),
    }
    found("chromium").expect("chromium installed but not on the PATH")
}

/// A screenshot of `page` (with `query`) in headless Chromium, as RGB rows.
fn screenshot(browser: &Path, page: &Path, query: &str, out: &Path) -> (u32, u32, Vec<u8>) {
    let url = format!("file://{}{query}", page.display());
    let profile = out.with_extension("profile");
    let run = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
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
        .output()
        .expect("run chromium");
    assert!(
        run.status.success() && out.exists(),
        "chromium did not take the screenshot of {url}: {}",
        String::from_utf8_lossy(&run.stderr)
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

/// The pixels of the robot: saturated and not the targets' green, outside the bands of the
/// page's text (the heading box at the top, the control bar at the bottom). Their count and
/// centroid.
fn robot_pixels(w: u32, h: u32, rgb: &[u8]) -> (usize, [f64; 2]) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for y in 130..h.saturating_sub(60) {
        for x in 0..w {
            let i = ((y * w + x) * 3) as usize;
            let (r, g, b) = (
                f64::from(rgb[i]),
                f64::from(rgb[i + 1]),
                f64::from(rgb[i + 2]),
            );
            let max = r.max(g).max(b);
            let min = r.min(g).min(b);
            let saturated = max > 50.0 && (max - min) / max > 0.35;
            let green = g >= r && g >= b;
            if saturated && !green {
                n += 1;
                sx += f64::from(x);
                sy += f64::from(y);
            }
        }
    }
    (n, [sx / n.max(1) as f64, sy / n.max(1) as f64])
}

#[test]
fn a_replay_page_draws_the_robot_and_moves_it_in_headless_chromium() {
    let browser = chromium();
    let dir = tempfile::tempdir().unwrap();
    // A smoke run with 20-s episodes, so that the page has a 15th second.
    let config = dir.path().join("long-episodes.toml");
    std::fs::write(&config, "[task]\nsim_seconds = 20.0\n").unwrap();
    let db = dir.path().join("smoke.sqlite");
    let run = coevo(&[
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
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );

    // The individual that moved its core furthest: the best fitness, with hinges.
    let csv = export(&db);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (id, post, h) = (col("id"), col("post_fitness"), col("h"));
    let best = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| r[h] != "0")
        .max_by(|a, b| {
            let f = |r: &Vec<&str>| r[post].parse::<f64>().unwrap();
            f(a).total_cmp(&f(b))
        })
        .expect("an individual with hinges");
    let page = dir.path().join("replay.html");
    let out = coevo(&[
        "replay",
        "--db",
        db.to_str().unwrap(),
        "--individual",
        best[id],
        "--html",
        page.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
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
        let mut colours: Vec<[u8; 3]> = rgb.chunks(3).map(|p| [p[0], p[1], p[2]]).collect();
        colours.sort_unstable();
        colours.dedup();
        assert!(
            colours.len() > 100,
            "the page at {name} is not drawn: {} colours",
            colours.len()
        );
    }
    let (n0, c0) = robot_pixels(w0, h0, &at0);
    let (n15, c15) = robot_pixels(w15, h15, &at15);
    assert!(
        n0 > 30 && n15 > 30,
        "no robot drawn: {n0} and {n15} robot pixels"
    );
    let moved = (c15[0] - c0[0]).hypot(c15[1] - c0[1]);
    let differ = at0.iter().zip(&at15).filter(|(a, b)| a != b).count();
    eprintln!(
        "robot: {n0} px at {c0:?}, {n15} px at {c15:?}: moved {moved:.1} px; {differ} bytes differ"
    );
    assert!(
        moved > 3.0,
        "the robot is not elsewhere at 15 s: its pixels' centre moved {moved:.1} px"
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
    let out = coevo(&[
        "eval",
        "--tree",
        tree.to_str().unwrap(),
        "--json",
        "--html",
        page.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::metadata(&page).unwrap().len();
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["html_bytes"], bytes);
    eprintln!("a 40-s replay page: {bytes} bytes");
    assert!(bytes < 2_000_000, "{bytes} bytes");
    assert!(bytes > 850_000, "three.js is not embedded: {bytes} bytes");
}

/// The 10-module "+" of the reference vectors (5 hinges).
const PLUS_10: &str = r#"{"type": "core", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0, "children": {"front": {"type": "hinge", "rotation": 0}}}}}, "right": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "back": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}, "left": {"type": "hinge", "rotation": 0, "children": {"attachment": {"type": "brick", "rotation": 0}}}}}"#;
