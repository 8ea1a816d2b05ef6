//! `report` end to end: the real binary writes the page, Debian's headless chromium loads it,
//! and the checks read the DOM the browser produced (and a screenshot): the figures are there,
//! the thumbnails are PNGs, and the deletion table says what `prune --json` says for the same
//! input and thresholds.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use common::*;

const SMALL: &str = "robomimic_small.hdf5";
const SIDECAR: &str = "robomimic_small_scores.parquet";

/// The counts of the deletion table, named as `prune --json` names them.
const TABLE_KEYS: [&str; 10] = common::DECISION_COUNTS;

/// Debian's chromium (or SCIZOR_CHROMIUM). Missing is a failure, not a skip.
fn chromium() -> PathBuf {
    let path =
        std::env::var_os("SCIZOR_CHROMIUM").map(PathBuf::from).unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    assert!(
        path.exists(),
        "{} not found: the report tests load the page in a real headless browser. \
         scripts/install-deps.sh installs Debian's chromium package (or: apt-get install chromium; \
         or set SCIZOR_CHROMIUM to a chromium binary)",
        path.display()
    );
    path
}

/// Runs headless chromium on `page` with `extra` options, stdout to a file, with a fresh
/// profile and a time limit; returns stdout.
fn headless(page: &Path, extra: &[String], work: &Path) -> String {
    let profile = tempfile::tempdir_in(work).unwrap();
    let stdout_path = work.join(format!("chromium-{}.out", std::process::id()));
    let stdout = std::fs::File::create(&stdout_path).unwrap();
    let stderr_path = work.join("chromium.err");
    let stderr = std::fs::File::create(&stderr_path).unwrap();
    let url = format!("file://{}", page.canonicalize().unwrap().display());
    let mut child = Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(&url)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .expect("start chromium");
    let deadline = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "chromium did not finish in 120 s on {url}:\n{}",
                std::fs::read_to_string(&stderr_path).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(
        status.success(),
        "chromium failed ({status}) on {url}:\n{}",
        std::fs::read_to_string(&stderr_path).unwrap_or_default()
    );
    std::fs::read_to_string(&stdout_path).unwrap()
}

/// The serialized DOM chromium produced for the page.
fn dump_dom(page: &Path, work: &Path) -> String {
    let dom = headless(page, &["--dump-dom".into()], work);
    assert!(dom.contains("</html>"), "chromium printed no DOM:\n{}", &dom[..dom.len().min(2000)]);
    dom
}

/// Start tags named `name` in serialized HTML, as attribute maps (the browser serializes
/// every attribute value in double quotes).
fn tags(dom: &str, name: &str) -> Vec<HashMap<String, String>> {
    let open = format!("<{name}");
    let mut out = Vec::new();
    let mut rest = dom;
    while let Some(at) = rest.find(&open) {
        let after = &rest[at + open.len()..];
        rest = after;
        if !after.starts_with([' ', '>', '\n', '\t', '/']) {
            continue;
        }
        let end = after.find('>').expect("unterminated tag");
        out.push(attributes(&after[..end]));
        rest = &after[end..];
    }
    out
}

fn attributes(mut text: &str) -> HashMap<String, String> {
    let mut map = HashMap::new();
    loop {
        text = text.trim_start_matches([' ', '\n', '\t', '/']);
        if text.is_empty() {
            return map;
        }
        let name_end = text.find(['=', ' ', '\n', '\t']).unwrap_or(text.len());
        let name = text[..name_end].to_string();
        text = &text[name_end..];
        if let Some(value) = text.strip_prefix("=\"") {
            let end = value.find('"').expect("unterminated attribute");
            let raw = &value[..end];
            map.insert(
                name,
                raw.replace("&quot;", "\"").replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&"),
            );
            text = &value[end + 1..];
        } else {
            map.insert(name, String::new());
        }
    }
}

fn has_class(tag: &HashMap<String, String>, class: &str) -> bool {
    tag.get("class").is_some_and(|c| c.split_whitespace().any(|c| c == class))
}

/// The text of the deletion-table cell for `key`, and its exact value attribute.
fn table_cell(dom: &str, key: &str) -> (u64, u64) {
    let marker = format!("data-key=\"{key}\"");
    let at = dom.find(&marker).unwrap_or_else(|| panic!("no table cell {key} in the DOM"));
    let tag_end = at + dom[at..].find('>').unwrap();
    let tag = attributes(&dom[dom[..at].rfind('<').unwrap() + 3..tag_end]);
    let text_end = tag_end + dom[tag_end..].find('<').unwrap();
    let text: String = dom[tag_end + 1..text_end].chars().filter(|c| c.is_ascii_digit()).collect();
    (
        tag["data-value"].parse().unwrap_or_else(|_| panic!("{key}: data-value {:?}", tag["data-value"])),
        text.parse().unwrap_or_else(|_| panic!("{key}: cell text {text:?}")),
    )
}

fn threshold_cell(dom: &str, key: &str) -> Option<f64> {
    let tag = tags(dom, "td").into_iter().find(|t| t.get("data-key").map(String::as_str) == Some(key))?;
    tag.get("data-value").filter(|v| !v.is_empty()).map(|v| v.parse().unwrap())
}

struct Rendered {
    dom: String,
    summary: serde_json::Value,
    prune: serde_json::Value,
    prune_stdout: String,
}

/// A number of prune's JSON summary read from its text with Rust's exact parser: serde_json
/// without `float_roundtrip` may read a float one unit in the last place off.
fn exact_number(json: &str, key: &str) -> Option<f64> {
    let marker = format!("\"{key}\": ");
    let at = json.find(&marker)? + marker.len();
    let text: String = json[at..].chars().take_while(|c| !matches!(c, ',' | '\n' | '}')).collect();
    text.trim().parse().ok()
}

/// Writes the report with `options` (and the report-only `extra`), loads it in chromium, and
/// runs prune with the same `options` for comparison.
fn render(dir: &Path, options: &[&str], extra: &[&str]) -> Rendered {
    let src = testdata(SMALL);
    let page = dir.join("report.html");
    let mut args = vec!["report", s(&src), "--out", s(&page), "--json"];
    args.extend_from_slice(options);
    args.extend_from_slice(extra);
    let summary = cli(&args).ok().json();
    assert_eq!(summary["output"].as_str(), Some(s(&page)));
    let html = std::fs::read_to_string(&page).unwrap();
    for external in ["<script", "<link", "src=\"http", "href=\"http", "url(", "@import"] {
        assert!(!html.contains(external), "the report must be self-contained, found {external:?}");
    }
    let out = dir.join("pruned.hdf5");
    let mut args = vec!["prune", s(&src), s(&out), "--json", "--force"];
    args.extend_from_slice(options);
    let run = cli(&args).ok();
    let prune = run.json();
    Rendered { dom: dump_dom(&page, dir), summary, prune, prune_stdout: run.stdout }
}

fn n(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

/// The deletion table in the browser's DOM equals prune's summary, and so do the resolved
/// thresholds.
fn assert_table_matches_prune(r: &Rendered) {
    for key in TABLE_KEYS {
        let (value, text) = table_cell(&r.dom, key);
        assert_eq!(value, n(&r.prune, key), "{key}: report {value}, prune {}", r.prune[key]);
        assert_eq!(text, value, "{key}: the visible number differs from its value");
        assert_eq!(n(&r.summary, key), value, "{key}: report --json");
    }
    let (removed, _) = table_cell(&r.dom, "removed_total");
    assert_eq!(removed + n(&r.prune, "transitions_kept"), n(&r.prune, "transitions_in"));
    for key in ["subop_threshold", "dedup_threshold"] {
        assert_eq!(threshold_cell(&r.dom, key), exact_number(&r.prune_stdout, key), "{key}");
        assert_eq!(threshold_cell(&r.dom, key).is_some(), r.prune[key].is_number(), "{key}");
    }
}

/// Thumbnails: `<img>` elements whose data decodes as PNG of at most 96 px wide; returns
/// how many.
fn assert_thumbnails_are_pngs(dom: &str) -> usize {
    let images: Vec<_> = tags(dom, "img").into_iter().filter(|t| has_class(t, "thumb")).collect();
    for img in &images {
        let src = &img["src"];
        let data = src
            .strip_prefix("data:image/png;base64,")
            .unwrap_or_else(|| panic!("not a PNG data URI: {}", &src[..40.min(src.len())]));
        let bytes = base64::engine::general_purpose::STANDARD.decode(data).expect("base64");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        let decoded = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).expect("decodes as PNG");
        assert!(decoded.width() <= 96 && decoded.width() >= 32, "{} px wide", decoded.width());
        assert_eq!(img["width"], decoded.width().to_string());
        assert_eq!(img["height"], decoded.height().to_string());
    }
    images.len()
}

#[test]
fn report_of_in_file_scores_renders_in_chromium_and_matches_prune() {
    let dir = tempfile::tempdir().unwrap();
    let r = render(dir.path(), &[], &[]);
    assert_table_matches_prune(&r);
    assert_eq!(n(&r.prune, "transitions_in"), 557);

    // Two histograms, the mixed score and the dedup similarity, each with its threshold line.
    let svgs = tags(&r.dom, "svg");
    let histograms: Vec<_> = svgs.iter().filter(|t| has_class(t, "histogram")).collect();
    let kinds: Vec<&str> = histograms.iter().map(|t| t["data-kind"].as_str()).collect();
    assert_eq!(kinds, vec!["subop", "dedup"]);
    assert_eq!(r.dom.matches("<g class=\"threshold\">").count(), 2, "one threshold line per histogram");

    // A timeline for every episode (12 <= 50), in dataset order.
    let info = cli(&["info", s(&testdata(SMALL)), "--json"]).ok().json();
    let keys: Vec<&str> = info["episode_keys"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
    let timelines: Vec<&str> =
        svgs.iter().filter(|t| has_class(t, "timeline")).map(|t| t["data-episode"].as_str()).collect();
    assert_eq!(timelines, keys);
    assert_eq!(n(&r.summary, "timelines"), 12);
    // Shaded removed ranges cover exactly the removed transitions (ranges are [start, end)).
    let shaded: u64 = tags(&r.dom, "rect")
        .iter()
        .filter(|t| has_class(t, "removed"))
        .map(|t| t["data-end"].parse::<u64>().unwrap() - t["data-start"].parse::<u64>().unwrap())
        .sum();
    assert_eq!(shaded, n(&r.prune, "transitions_in") - n(&r.prune, "transitions_kept"));

    // Thumbnails of the first 12 removed segments: start, middle, end frame of the camera.
    let segments = n(&r.summary, "removed_segments");
    assert!(segments >= 12, "{}", r.summary);
    let strips = tags(&r.dom, "div").into_iter().filter(|t| has_class(t, "strip")).count();
    assert_eq!(strips, 12);
    let thumbs = assert_thumbnails_are_pngs(&r.dom);
    assert_eq!(thumbs as u64, n(&r.summary, "thumbnails"));
    assert!((12..=36).contains(&thumbs), "{thumbs} thumbnails");
    assert_eq!(r.summary["camera"].as_str(), Some("obs/agentview_image"));

    // The settings name the rules and what they resolved to.
    assert!(r.dom.contains("remove the top 29.3% of mixed scores"));
    assert!(r.dom.contains("history H = 1, action chunk K = 1"));

    // A screenshot of the page as a researcher sees it.
    let shot = dir.path().join("report.png");
    let page = dir.path().join("report.html");
    headless(
        &page,
        &[format!("--screenshot={}", shot.display()), "--window-size=1280,4000".into(), "--hide-scrollbars".into()],
        dir.path(),
    );
    let png = image::open(&shot).expect("chromium wrote a PNG screenshot").to_rgb8();
    assert_eq!((png.width(), png.height()), (1280, 4000));
    // Not blank: the page has many colours (figures, thumbnails), not one background.
    let mut colours: Vec<[u8; 3]> = png.pixels().step_by(97).map(|p| p.0).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 200, "the screenshot looks blank ({} colours)", colours.len());
    if let Some(keep) = std::env::var_os("SCIZOR_REPORT_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }
}

#[test]
fn explicit_thresholds_and_chunking_give_prunes_decision_with_context() {
    let dir = tempfile::tempdir().unwrap();
    let options = [
        "--subop-remove",
        "0.2",
        "--dedup-threshold",
        "0.99",
        "--alpha",
        "0.3",
        "--history",
        "2",
        "--horizon",
        "4",
        "--merge-gap",
        "1",
    ];
    let r = render(dir.path(), &options, &["--thumbnails", "3"]);
    assert_table_matches_prune(&r);
    let context = n(&r.prune, "context_frames");
    assert!(context > 0, "H 2 / K 4 writes context: {}", r.prune);
    // Context frames are marked on the timelines, one dot each (every episode is scored and shown).
    let dots = tags(&r.dom, "circle").into_iter().filter(|t| has_class(t, "context")).count() as u64;
    assert_eq!(dots, context);
    assert_eq!(
        tags(&r.dom, "td").iter().find(|t| t.get("data-key").map(String::as_str) == Some("dedup_threshold")).unwrap()
            ["data-value"],
        "0.99"
    );
    assert!(r.dom.contains("history H = 2, action chunk K = 4, merge gap 1"));
    assert_eq!(tags(&r.dom, "div").into_iter().filter(|t| has_class(t, "strip")).count(), 3);
    assert!(assert_thumbnails_are_pngs(&r.dom) >= 3);
}

#[test]
fn a_sidecar_table_gives_the_same_decision_as_prune_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let table = testdata(SIDECAR);
    let options = ["--scores", s(&table), "--preset", "paper"];
    let r = render(dir.path(), &options, &["--camera", "obs/robot0_eye_in_hand_image"]);
    assert_table_matches_prune(&r);
    assert!(r.summary["scores"].as_str().unwrap().ends_with("(sidecar)"));
    assert_eq!(r.summary["camera"].as_str(), Some("obs/robot0_eye_in_hand_image"));
    let svgs = tags(&r.dom, "svg");
    assert_eq!(svgs.iter().filter(|t| has_class(t, "histogram")).count(), 2);
    assert_eq!(svgs.iter().filter(|t| has_class(t, "timeline")).count(), 12);
    assert!(r.dom.contains("absolute: remove transitions with m &gt; 0.58"));
    assert_thumbnails_are_pngs(&r.dom);
}

#[test]
fn an_existing_report_needs_force_and_a_failed_run_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let src = testdata(SMALL);
    let page = dir.path().join("report.html");
    std::fs::write(&page, "old").unwrap();
    let refused = cli(&["report", s(&src), "--out", s(&page)]);
    assert_eq!(refused.status, 1);
    assert!(refused.stderr.contains("--force"), "{}", refused.stderr);
    assert_eq!(std::fs::read_to_string(&page).unwrap(), "old");
    let bad_camera = cli(&["report", s(&src), "--out", s(&page), "--force", "--camera", "obs/nope"]);
    assert_eq!(bad_camera.status, 1);
    assert!(bad_camera.stderr.contains("obs/agentview_image"), "lists the cameras: {}", bad_camera.stderr);
    assert_eq!(listing(dir.path()), vec!["report.html"]);
    let text = cli(&["report", s(&src), "--out", s(&page), "--force"]).ok();
    assert!(text.stdout.starts_with("report ") && text.stdout.lines().count() == 1, "{}", text.stdout);
    assert!(std::fs::read_to_string(&page).unwrap().starts_with("<!DOCTYPE html>"));
    assert_eq!(listing(dir.path()), vec!["report.html"]);
}

#[test]
fn help_shows_examples_and_the_shared_options() {
    let help = cli(&["report", "--help"]).ok().stdout;
    for needle in [
        "Examples:",
        "scizor-convert report demos.hdf5 --out report.html",
        "--subop-remove",
        "--history",
        "--scores",
        "--thumbnails",
    ] {
        assert!(help.contains(needle), "{needle} missing from:\n{help}");
    }
    let top = cli(&["--help"]).ok().stdout;
    assert!(top.contains("Write an HTML report of a curation"), "{top}");
}
