//! The corruption campaign: seeded mutants of the real fixtures of every format, each read by
//! info, validate, convert and prune (with a sidecar). Whatever the bytes, every command must
//! exit 0 or 1 (never a signal or a panic's 101) within a bound, an error must name the file,
//! nothing may be left beside the target, and the input must be unchanged.
//!
//! The suite runs SCIZOR_CORRUPT_N mutants per format (50 unless set) on SCIZOR_CORRUPT_SEED;
//! `bench/corrupt.sh N SEED` runs more on a release build and writes the tallies
//! (SCIZOR_CORRUPT_REPORT) that docs/reliability.md quotes.

mod common;
#[path = "corruption/mutate.rs"]
mod mutate;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use arrow::array::{Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use common::{cli, fixture, s, testdata, SENSORS_MAPPING};
use mutate::{mutate, tree_digest, Mutation, Rng};

fn setting(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// A dataset the campaign damages, with what its commands need beyond the input.
struct Subject {
    /// The clean dataset (file or folder).
    path: PathBuf,
    /// The output's name: a file name for single-file formats, a folder for the others.
    out_name: &'static str,
    /// Flags every command gets (a topic mapping for MCAP).
    flags: Vec<String>,
}

#[derive(Default, Debug, Clone)]
struct Tally {
    runs: u64,
    exit_ok: u64,
    exit_error: u64,
    crashes: u64,
    /// Panics caught and reported as errors: safe for the user, still a bug to fix.
    panics: u64,
    /// Native code (libhdf5, FFmpeg) killed by a signal, contained by the supervisor: exit 1,
    /// nothing left. Not a failure of ours; counted so the figures say how often it happens.
    contained: u64,
    hangs: u64,
    unnamed_errors: u64,
    outputs_left: u64,
    inputs_changed: u64,
}

impl Tally {
    fn failures(&self) -> u64 {
        self.crashes + self.panics + self.hangs + self.unnamed_errors + self.outputs_left + self.inputs_changed
    }
}

enum Outcome {
    Exited(i32),
    Signal(i32),
    Hung,
}

/// The binary under test: this build's, or SCIZOR_BIN (a copy, so a long campaign is not
/// disturbed by rebuilds).
fn binary() -> PathBuf {
    std::env::var_os("SCIZOR_BIN").map(PathBuf::from).unwrap_or_else(|| env!("CARGO_BIN_EXE_scizor-convert").into())
}

fn run_bounded(args: &[String], limit: Duration) -> (Outcome, String) {
    let mut child = Command::new(binary())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start scizor-convert");
    // Both streams are drained on threads so a chatty child cannot block on a full pipe; what
    // the command said is stdout (validate lists violations there) then stderr.
    let drain = |mut stream: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            stream.read_to_string(&mut text).ok();
            text
        })
    };
    let stdout = drain(Box::new(child.stdout.take().unwrap()));
    let stderr = drain(Box::new(child.stderr.take().unwrap()));
    let reader = std::thread::spawn(move || stdout.join().unwrap_or_default() + &stderr.join().unwrap_or_default());
    let started = Instant::now();
    let outcome = loop {
        if let Some(status) = child.try_wait().unwrap() {
            use std::os::unix::process::ExitStatusExt;
            break match (status.code(), status.signal()) {
                (Some(code), _) => Outcome::Exited(code),
                (None, Some(signal)) => Outcome::Signal(signal),
                (None, None) => Outcome::Signal(0),
            };
        }
        if started.elapsed() > limit {
            child.kill().ok();
            child.wait().ok();
            break Outcome::Hung;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    (outcome, reader.join().unwrap_or_default())
}

/// A sidecar for the clean dataset: every frame scored, a third of the episodes with a
/// suboptimal tail, so prune cuts inside episodes.
fn write_sidecar(subject: &Subject, dir: &Path) -> PathBuf {
    let mut args = vec!["info".to_string(), s(&subject.path).to_string(), "--json".into()];
    args.extend(subject.flags.iter().cloned());
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let info = cli(&refs).ok().json();
    let keys = info["episode_keys"].as_array().expect("info --json lists episode keys");
    let lengths = info["episode_lengths"].as_array().unwrap();
    let (mut episode, mut frame, mut subop) = (Vec::new(), Vec::new(), Vec::new());
    for (i, (key, n)) in keys.iter().zip(lengths).enumerate() {
        for t in 0..n.as_i64().unwrap() {
            episode.push(key.as_str().unwrap().to_string());
            frame.push(t);
            subop.push(if i % 3 == 0 && t >= 5 { 0.9 } else { 0.1 });
        }
    }
    let schema = Arc::new(Schema::new(vec![
        Field::new("episode", DataType::Utf8, false),
        Field::new("frame", DataType::Int64, false),
        Field::new("subop_score", DataType::Float64, false),
    ]));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(StringArray::from(episode)),
            Arc::new(Int64Array::from(frame)),
            Arc::new(Float64Array::from(subop)),
        ],
    )
    .unwrap();
    let path = dir.join("scores.parquet");
    let mut writer = parquet::arrow::ArrowWriter::try_new(std::fs::File::create(&path).unwrap(), schema, None).unwrap();
    writer.write(&batch).unwrap();
    writer.close().unwrap();
    path
}

fn copy_tree(from: &Path, to: &Path) {
    if from.is_file() {
        std::fs::copy(from, to).unwrap();
        return;
    }
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap().flatten() {
        copy_tree(&entry.path(), &to.join(entry.file_name()));
    }
}

/// Runs the campaign on `subjects` (mutant i damages subject i mod len) and asserts no failure.
fn campaign(format: &str, subjects: Vec<Subject>) {
    let count = setting("SCIZOR_CORRUPT_N", 50);
    let seed = setting("SCIZOR_CORRUPT_SEED", 20261223);
    let cases: Vec<(u64, u64)> = (0..count).map(|index| (seed, index)).collect();
    let limit = Duration::from_secs(setting("SCIZOR_CORRUPT_TIMEOUT_S", 120));
    run_cases(format, &subjects, &cases, &seed.to_string(), limit);
}

/// Runs mutant `index` of `seed` for each of `cases` (mutant i damages subject i mod len) and
/// asserts no failure.
fn run_cases(format: &str, subjects: &[Subject], cases: &[(u64, u64)], seeds: &str, limit: Duration) {
    let count = cases.len() as u64;
    let work = tempfile::tempdir().unwrap();
    let sidecars: Vec<PathBuf> = subjects
        .iter()
        .enumerate()
        .map(|(i, subject)| {
            let dir = work.path().join(format!("sidecar-{i}"));
            std::fs::create_dir(&dir).unwrap();
            write_sidecar(subject, &dir)
        })
        .collect();
    let mut tallies: BTreeMap<&'static str, Tally> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut kinds: BTreeMap<&'static str, u64> = BTreeMap::new();
    let mut contained_examples: Vec<String> = Vec::new();
    let started = Instant::now();
    for &(seed, index) in cases {
        let which = index as usize % subjects.len();
        let subject = &subjects[which];
        let mut rng = Rng::new(seed ^ (index.wrapping_mul(0x2545_F491_4F6C_DD1D)) ^ format.len() as u64);
        let case = work.path().join(format!("case-{index}"));
        std::fs::create_dir(&case).unwrap();
        // Under its own parent's name: an RLDS version folder must sit in a folder named as
        // the dataset, or validate reports only that.
        let parent = subject.path.parent().and_then(|p| p.file_name()).unwrap_or_default();
        let input = case.join(parent).join(subject.path.file_name().unwrap());
        std::fs::create_dir_all(input.parent().unwrap()).unwrap();
        copy_tree(&subject.path, &input);
        let mutation = mutate(&input, &mut rng);
        *kinds.entry(mutation.kind).or_default() += 1;
        // SCIZOR_CORRUPT_KEEP=DIR keeps a copy of every mutant, to look at one by hand.
        if let Some(keep) = std::env::var_os("SCIZOR_CORRUPT_KEEP") {
            let kept = PathBuf::from(keep).join(format!("{format}-{seed}-{index}"));
            std::fs::create_dir_all(&kept).unwrap();
            copy_tree(&input, &kept.join(input.file_name().unwrap()));
        }
        let before = tree_digest(&input);
        let out_dir = case.join("out");
        std::fs::create_dir(&out_dir).unwrap();
        let target = out_dir.join(subject.out_name);
        let commands: [(&str, Vec<String>); 4] = [
            ("info", vec!["info".into(), s(&input).into(), "--json".into()]),
            ("validate", vec!["validate".into(), s(&input).into(), "--json".into()]),
            ("convert", vec!["convert".into(), s(&input).into(), s(&target).into(), "--quiet".into()]),
            (
                "prune",
                vec![
                    "prune".into(),
                    s(&input).into(),
                    s(&target).into(),
                    "--scores".into(),
                    s(&sidecars[which]).into(),
                    "--subop-threshold".into(),
                    "0.5".into(),
                    "--quiet".into(),
                ],
            ),
        ];
        for (name, mut args) in commands {
            args.extend(subject.flags.iter().cloned());
            let tally = tallies.entry(name).or_default();
            tally.runs += 1;
            let (outcome, stderr) = run_bounded(&args, limit);
            let mut problems = Vec::new();
            match outcome {
                Outcome::Exited(0) => tally.exit_ok += 1,
                Outcome::Exited(1) if stderr.contains("this is a bug in scizor-convert") => {
                    tally.exit_error += 1;
                    tally.panics += 1;
                    problems.push("a panic, caught".to_string());
                }
                Outcome::Exited(1) => {
                    tally.exit_error += 1;
                    if stderr.contains("(the file is likely corrupt); nothing was written") {
                        tally.contained += 1;
                        if contained_examples.len() < 3 {
                            let said = stderr.trim().lines().last().unwrap_or("").to_string();
                            contained_examples
                                .push(format!("mutant {index} ({} {}) {name}: {said}", mutation.file, mutation.kind));
                        }
                    }
                    if !names_the_file(&stderr, &input, &mutation) {
                        tally.unnamed_errors += 1;
                        problems.push("the error names no file".to_string());
                    }
                }
                Outcome::Exited(code) => {
                    tally.crashes += 1;
                    problems.push(format!("exit {code}"));
                }
                Outcome::Signal(signal) => {
                    tally.crashes += 1;
                    problems.push(format!("killed by signal {signal}"));
                }
                Outcome::Hung => {
                    tally.hangs += 1;
                    problems.push(format!("still running after {limit:?}"));
                }
            }
            let left: Vec<String> = std::fs::read_dir(&out_dir)
                .unwrap()
                .flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| !(matches!(outcome, Outcome::Exited(0)) && n == subject.out_name))
                .collect();
            if !left.is_empty() {
                tally.outputs_left += 1;
                problems.push(format!("left beside the target: {left:?}"));
            }
            if !problems.is_empty() {
                failures.push(format!(
                    "{format} mutant {index} (seed {seed}; {} {} {}) {name}: {}\n  stderr: {}",
                    mutation.file,
                    mutation.kind,
                    mutation.detail,
                    problems.join("; "),
                    stderr.trim().lines().last().unwrap_or("")
                ));
            }
            // Each command starts from an empty output folder.
            std::fs::remove_dir_all(&out_dir).ok();
            std::fs::create_dir(&out_dir).unwrap();
        }
        if tree_digest(&input) != before {
            tallies.entry("prune").or_default().inputs_changed += 1;
            failures.push(format!("{format} mutant {index}: the input changed ({} {})", mutation.file, mutation.kind));
        }
        std::fs::remove_dir_all(&case).ok();
    }
    for example in &contained_examples {
        eprintln!("{format}: native crash contained: {example}");
    }
    let seen = Seen { tallies: &tallies, kinds: &kinds, failures: &failures, contained_examples: &contained_examples };
    report(format, count, seeds, started.elapsed(), &seen);
    assert!(failures.is_empty(), "{} failure(s):\n{}", failures.len(), failures.join("\n"));
}

/// An error names the dataset it was given or the damaged file inside it.
fn names_the_file(stderr: &str, input: &Path, mutation: &Mutation) -> bool {
    let file_name = Path::new(&mutation.file).file_name().map(|n| n.to_string_lossy().into_owned());
    stderr.contains(s(input)) || file_name.is_some_and(|n| stderr.contains(&n))
}

/// What a campaign saw, for the report.
struct Seen<'a> {
    tallies: &'a BTreeMap<&'static str, Tally>,
    kinds: &'a BTreeMap<&'static str, u64>,
    failures: &'a [String],
    contained_examples: &'a [String],
}

fn report(format: &str, count: u64, seed: &str, elapsed: Duration, seen: &Seen) {
    let Seen { tallies, kinds, failures, contained_examples } = *seen;
    let mut text = format!(
        "{format}: {count} mutants, seed {seed}, {:.0} s, {} failure(s); mutations {kinds:?}\n",
        elapsed.as_secs_f64(),
        failures.len()
    );
    for (command, t) in tallies {
        text.push_str(&format!(
            "  {command:<8} runs {:>4}  exit0 {:>4}  exit1 {:>4}  crashes {}  panics {}  contained {}  hangs {}  unnamed {}  left {}  changed {}\n",
            t.runs, t.exit_ok, t.exit_error, t.crashes, t.panics, t.contained, t.hangs, t.unnamed_errors, t.outputs_left, t.inputs_changed
        ));
    }
    eprint!("{text}");
    if let Ok(path) = std::env::var("SCIZOR_CORRUPT_REPORT") {
        let row = serde_json::json!({
            "format": format, "mutants": count, "seed": seed, "seconds": elapsed.as_secs_f64(),
            "mutations": kinds, "failures": failures, "contained_examples": contained_examples,
            "commands": tallies.iter().map(|(c, t)| (c.to_string(), serde_json::json!({
                "runs": t.runs, "exit_0": t.exit_ok, "exit_1": t.exit_error, "crashes": t.crashes, "panics": t.panics, "native_crashes_contained": t.contained,
                "hangs": t.hangs, "unnamed_errors": t.unnamed_errors, "outputs_left": t.outputs_left,
                "inputs_changed": t.inputs_changed, "failures": t.failures(),
            }))).collect::<serde_json::Map<_, _>>(),
        });
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(path).unwrap();
        writeln!(file, "{row}").unwrap();
    }
}

fn robomimic_subjects() -> Vec<Subject> {
    ["robomimic_libero_small.hdf5", "robomimic_mimicgen_small.hdf5"]
        .into_iter()
        .map(|name| Subject { path: testdata(name), out_name: "out.hdf5", flags: vec![] })
        .collect()
}

fn rlds_subjects() -> Vec<Subject> {
    vec![Subject { path: fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0"), out_name: "out", flags: vec![] }]
}

/// v3.0 metadata, v2.1 with its MP4s, and v3.0 with MP4s made from the v2.1 fixture (the v3.0
/// fixture ships without videos, so only its metadata can be read whole); the folder holding
/// the made one lives as long as the returned guard.
fn lerobot_subjects() -> (tempfile::TempDir, Vec<Subject>) {
    let made = tempfile::tempdir().unwrap();
    let v30 = made.path().join("g1_v30");
    cli(&["convert", s(&fixture("lerobot/v21_g1")), s(&v30), "--skip-corrupt", "--quiet"]).ok();
    let subjects = vec![
        Subject { path: fixture("lerobot/v30_rerun"), out_name: "out", flags: vec![] },
        Subject { path: v30, out_name: "out", flags: vec![] },
        Subject { path: fixture("lerobot/v21_g1"), out_name: "out", flags: vec!["--skip-corrupt".into()] },
    ];
    (made, subjects)
}

/// A ROS 2 recording with zstd chunks, read through a topic mapping (kept in the guard).
fn mcap_subjects() -> (tempfile::TempDir, Vec<Subject>) {
    let mapping_dir = tempfile::tempdir().unwrap();
    let mapping = mapping_dir.path().join("sensors.toml");
    std::fs::write(&mapping, SENSORS_MAPPING).unwrap();
    let subjects = vec![Subject {
        path: fixture("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap"),
        out_name: "out.mcap",
        flags: vec!["--mapping".into(), s(&mapping).into()],
    }];
    (mapping_dir, subjects)
}

#[test]
fn damaged_robomimic_files_never_crash() {
    campaign("robomimic", robomimic_subjects());
}

#[test]
fn damaged_rlds_datasets_never_crash() {
    campaign("rlds", rlds_subjects());
}

#[test]
fn damaged_lerobot_datasets_never_crash() {
    let (_made, subjects) = lerobot_subjects();
    campaign("lerobot", subjects);
}

#[test]
fn damaged_mcap_recordings_never_crash() {
    let (_mapping, subjects) = mcap_subjects();
    campaign("mcap", subjects);
}

/// Mutants (seed, number) that once failed, each a regression test of its fix: robomimic
/// copies whose libhdf5 errors named only the output (seeds 7 and 1), a robomimic datatype
/// whose damaged size made a prune read 4.7 GB for over a minute (seed 2, mutant 256; the bound
/// here is 30 s, which each of these takes a second or two to meet), MCAP errors that named
/// neither the recording (a truncated summary, seed 20261223) nor the input (a channel left
/// without its schema, seed 1).
#[test]
fn mutants_that_once_failed_stay_fixed() {
    let robomimic =
        [(7, 13), (7, 16), (7, 17), (7, 19), (7, 26), (7, 44), (1, 58), (1, 78), (1, 152), (1, 255), (2, 256)];
    let limit = Duration::from_secs(30);
    run_cases("robomimic", &robomimic_subjects(), &robomimic, "regressions", limit);
    let (_mapping, mcap) = mcap_subjects();
    run_cases("mcap", &mcap, &[(20261223, 3), (20261223, 9), (1, 189)], "regressions", limit);
}
