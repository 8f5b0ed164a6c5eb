//! The live page (`learner watch`) as a person meets it: a smoke run with the page on, opened in
//! headless Chromium (scripts/test.sh installs it), which runs the page's scripts; the test reads
//! the DOM the browser built. Also: the page's process dies and comes back without training
//! noticing, a wrong token gets nothing, a page off loopback without a token is refused, and a
//! client that never finishes its request cannot keep the page from stopping.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use crate::util::*;

const CHROMIUM: &str = "/usr/bin/chromium";

/// The smoke profile with its page on, on any free port.
const PAGE_ON: [&str; 2] = ["watch.enabled=true", "watch.port=0"];

fn page_url(run_dir: &Path) -> String {
    let file = run_dir.join("watch.url");
    wait_for(Duration::from_secs(90), "the page to write watch.url", || file.exists());
    std::fs::read_to_string(file).unwrap().trim().to_string()
}

/// The DOM after the page's scripts ran for `ms` of the browser's (virtual) time.
fn dom(url: &str, ms: u32, screenshot: Option<&Path>) -> String {
    assert!(Path::new(CHROMIUM).exists(), "{CHROMIUM} is missing: scripts/test.sh installs it (scripts/setup.sh --browser)");
    let mut c = Command::new(CHROMIUM);
    c.args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", &format!("--virtual-time-budget={ms}")]);
    match screenshot {
        Some(file) => c.args(["--window-size=1500,1100", &format!("--screenshot={}", file.display())]),
        None => c.arg("--dump-dom"),
    };
    let out = c.arg(url).output().expect("run chromium");
    assert!(out.status.success(), "chromium failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `data-frames` of every actor tile in the DOM, by actor id.
fn tiles(dom: &str) -> Vec<(u32, u64)> {
    let mut out = Vec::new();
    for tile in dom.split("<div class=\"tile").skip(1) {
        let attr = |name: &str| {
            let start = tile.find(&format!("{name}=\""))? + name.len() + 2;
            tile[start..].split('"').next()?.parse::<u64>().ok()
        };
        if let (Some(id), Some(frames)) = (attr("data-actor"), attr("data-frames")) {
            out.push((id as u32, frames));
        }
    }
    out
}

/// The number the page shows as the learner's update.
fn update_shown(dom: &str) -> Option<u64> {
    let start = dom.find("id=\"update\"")?;
    dom[start..].split('>').nth(1)?.split('<').next()?.trim().parse().ok()
}

/// One HTTP/1.1 GET; (status, body).
fn get(url: &str, path: &str, token: Option<&str>) -> (u16, String) {
    get_as(url, path, token, None)
}

/// A GET that names another host than the page's own (`Host:`), as a rebound DNS name would.
fn get_as(url: &str, path: &str, token: Option<&str>, host: Option<&str>) -> (u16, String) {
    let address = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = std::net::TcpStream::connect(address).expect("connect to the page");
    let auth = token.map(|t| format!("Authorization: Bearer {t}\r\n")).unwrap_or_default();
    let host = host.unwrap_or(address);
    write!(s, "GET {path} HTTP/1.1\r\nHost: {host}\r\n{auth}Connection: close\r\n\r\n").unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let status = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let body = text.split_once("\r\n\r\n").map(|(_, b)| b.to_string()).unwrap_or_default();
    (status, body)
}

fn processes(run_dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read(run_dir.join("processes.json")).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default()
}

fn restarts(run_dir: &Path, name: &str) -> Option<u64> {
    processes(run_dir).iter().find(|p| p["name"] == name).and_then(|p| p["restarts"].as_u64())
}

fn screenshot_path() -> PathBuf {
    root().join("target/watch-page.png")
}

#[test]
fn the_live_page_shows_every_actor_and_a_chosen_actors_maps_in_a_real_browser_and_survives_its_own_death() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let mut c = launch_command(&run_dir, "pr-watch", &PAGE_ON);
    let mut launcher =
        c.env_remove("PLAYROOM_WATCH_TOKEN").stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let url = page_url(&run_dir);
    wait_for(Duration::from_secs(120), "some updates", || metrics(&run_dir).len() >= 5);
    // Without a token a loopback page answers to its own names only (no DNS rebinding).
    let port = url.rsplit(':').next().unwrap().trim_end_matches('/');
    assert_eq!(get_as(&url, "/api/state", None, Some(&format!("rebound.example:{port}"))).0, 421);
    assert_eq!(get_as(&url, "/api/state", None, Some(&format!("localhost:{port}"))).0, 200);

    // A tile is chosen through the URL's `#actor=K`, which is all a tile's click handler does
    // (`--dump-dom` cannot click); the page reacts to it as to a click.
    let first = dom(&format!("{url}#actor=1"), 6000, None);
    let shown = tiles(&first);
    let mut ids: Vec<u32> = shown.iter().map(|t| t.0).collect();
    ids.sort();
    assert_eq!(ids, [0, 1, 2, 3], "one tile per actor:\n{first}");
    assert!(shown.iter().all(|t| t.1 > 0), "every tile has drawn a frame: {shown:?}");
    assert!(first.contains("id=\"maps\" data-ready=\"1\" data-actor=\"1\""), "the chosen actor's maps are drawn:\n{first}");
    let maps = &first[first.find("id=\"maps\"").unwrap()..];
    assert!(maps[..maps.find("</div>").unwrap()].contains("<canvas"), "the maps are drawn on canvases");
    let u1 = update_shown(&first).expect("an update counter");
    std::thread::sleep(Duration::from_secs(4));
    let second = dom(&url, 3000, None);
    let u2 = update_shown(&second).expect("an update counter");
    assert!(u2 > u1, "the update counter rises: {u1} then {u2}");
    assert!(!second.contains("data-ready=\"1\""), "no maps until a tile is chosen");
    // For the README: what a person sees.
    dom(&format!("{url}#actor=0"), 6000, Some(&screenshot_path()));

    // The page's process dies; the launcher brings it back and training never notices.
    let watch = child_matching(launcher.id(), &["learner", " watch "]).expect("a watch process");
    let learner = child_matching(launcher.id(), &["learner", " run "]).expect("a learner process");
    let before = metrics(&run_dir).len();
    signal(watch, "KILL");
    wait_for(Duration::from_secs(30), "a new page process", || {
        child_matching(launcher.id(), &["learner", " watch "]).is_some_and(|p| p != watch)
    });
    wait_for(Duration::from_secs(30), "the new page's URL", || restarts(&run_dir, "watch") == Some(1));
    let url = page_url(&run_dir);
    assert_eq!(get(&url, "/api/state", None).0, 200, "the restarted page answers");
    wait_for(Duration::from_secs(60), "training to go on", || metrics(&run_dir).len() > before + 5);
    assert_eq!(child_matching(launcher.id(), &["learner", " run "]), Some(learner), "the learner was not restarted");
    for p in processes(&run_dir).iter().filter(|p| p["name"] != "watch") {
        assert_eq!(p["restarts"], 0, "{p}");
    }
    let updates: Vec<f64> = column(&metrics(&run_dir), "update");
    assert!(updates.windows(2).all(|w| w[1] == w[0] + 1.0), "metrics.csv has no gap");

    signal(launcher.id(), "INT");
    assert!(wait_exit(&mut launcher, Duration::from_secs(60)).success());
    assert!(!run_dir.join("watch.url").exists(), "a stopped page removes its URL");
}

#[test]
fn a_wrong_token_gets_nothing_a_page_off_loopback_needs_one_and_a_silent_client_cannot_hold_it_at_the_stop() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    // Refused before anything starts, naming the field and the way out.
    let refused = dir.path().join("refused");
    let (code, text) = output(
        launch_command(&refused, "pr-watch-off", &["watch.enabled=true", "watch.address=\"0.0.0.0\""]).env_remove("PLAYROOM_WATCH_TOKEN"),
    );
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("watch.address") && text.contains("PLAYROOM_WATCH_TOKEN"), "{text}");
    assert!(!refused.exists(), "nothing was written");

    let run_dir = dir.path().join("run");
    let mut c = launch_command(&run_dir, "pr-watch-token", &PAGE_ON);
    let mut launcher = c
        .env("PLAYROOM_WATCH_TOKEN", "s3cret-token")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let url = page_url(&run_dir);
    wait_for(Duration::from_secs(120), "some updates", || metrics(&run_dir).len() >= 2);
    for (path, token) in
        [("/api/state", None), ("/api/state", Some("s3cret")), ("/api/curves", Some("S3CRET-TOKEN")), ("/api/maps?actor=0", Some("x"))]
    {
        let (status, body) = get(&url, path, token);
        assert_eq!((status, body.as_str()), (401, ""), "{path} with {token:?}");
    }
    let (status, body) = get(&url, "/api/state", Some("s3cret-token"));
    assert_eq!(status, 200);
    assert!(body.contains("\"actors\""), "{body}");
    let (status, page) = get(&url, "/", None);
    assert!(
        status == 200 && page.contains("access token") && !page.contains(run_dir.to_str().unwrap()),
        "the page itself holds no run data"
    );

    // A client that opened a connection and never finished its request (as a browser's
    // preconnect does) must not keep the page from stopping: the launcher would kill it.
    let mut silent = std::net::TcpStream::connect(url.trim_start_matches("http://").trim_end_matches('/')).unwrap();
    write!(silent, "GET /api/state HTTP/1.1\r\n").unwrap();
    signal(launcher.id(), "INT");
    assert!(wait_exit(&mut launcher, Duration::from_secs(60)).success());
    let page_log = log(&run_dir, "watch");
    assert!(page_log.contains("the live page stopped"), "the page stopped by itself, not killed:\n{page_log}");
    drop(silent);
}
