//! `score` from tables computed elsewhere (progress-model probabilities, chunk embeddings),
//! checked against an independent numpy implementation of the reference maths, and fed to
//! `prune`.

mod common;

use common::*;

/// Makes, for a copy of the small sample: a probabilities table (a "perfect" model, except
/// that demo_3 stalls on frames 10..25) and an embeddings table (random per chunk, except that
/// demo_5's first chunk repeats demo_0's, whose actions are copied into the file too).
const MAKE_INPUTS: &str = r#"
import sys, h5py, numpy as np, pyarrow as pa, pyarrow.parquet as pq
path, probs_out, emb_out = sys.argv[1:4]
edges = [0, 0.5, 1, 2, 5, 10000]
def expected_bin(t):
    k = next((k for k in range(5) if edges[k] <= t < edges[k + 1]), 4)
    return min(max((t - edges[k]) / (edges[k + 1] - edges[k]) + k - 0.5, 0), 4)
def two_hot(g):
    p = np.zeros(5); k = int(np.floor(g)); f = g - k; p[k] += 1 - f
    if f > 0: p[k + 1] += f
    return p
f = h5py.File(path, 'r+')
f['data/demo_5/actions'][0:40] = f['data/demo_0/actions'][0:40]
rows = {'episode': [], 'frame': [], 'probs': []}
emb = {'episode': [], 'start': [], 'embedding': []}
rng = np.random.default_rng(0)
shared = rng.normal(size=64)
for name in f['data']:
    L = int(f['data'][name].attrs['num_samples'])
    for i in range(L):
        d = min(i + 40, L - 1) - i
        p = np.array([1.0, 0, 0, 0, 0]) if name == 'demo_3' and 10 <= i < 25 else two_hot(expected_bin(d / 20))
        rows['episode'].append(name); rows['frame'].append(i); rows['probs'].append(p.tolist())
    for s in range(0, L, 40):
        e = shared if (name in ('demo_0', 'demo_5') and s == 0) else rng.normal(size=64)
        emb['episode'].append(name); emb['start'].append(s); emb['embedding'].append(e.astype(np.float32).tolist())
pq.write_table(pa.table(rows), probs_out)
pq.write_table(pa.table(emb), emb_out)
"#;

/// The reference's rank_prob_to_score, written again in numpy, compared with the table.
const CHECK_SUBOP: &str = r#"
import sys, json, numpy as np, pyarrow.parquet as pq
probs = pq.read_table(sys.argv[1]).to_pydict()
scores = pq.read_table(sys.argv[2]).to_pandas() if False else pq.read_table(sys.argv[2]).to_pydict()
edges = [0, 0.5, 1, 2, 5, 10000]; f = 20.0; W = int(2.0 * f); lam = 0.5 ** (1 / f)
def g_of(t):
    k = next((k for k in range(5) if edges[k] <= t < edges[k + 1]), 4)
    return np.clip((t - edges[k]) / (edges[k + 1] - edges[k]) + k - 0.5, 0, 4)
no_discount = sys.argv[3:] == ['no_discount']
def find(node, key):
    if isinstance(node, dict):
        if key in node:
            return node[key]
        node = list(node.values())
    for child in node if isinstance(node, list) else []:
        hit = find(child, key)
        if hit is not None:
            return hit
settings = json.loads(pq.read_schema(sys.argv[2]).metadata[b'scizor.settings'])
by_ep = {}
for ep, fr, p in zip(probs['episode'], probs['frame'], probs['probs']):
    by_ep.setdefault(ep, {})[fr] = p
worst = 0.0
ours = {}
for ep, fr, s in zip(scores['episode'], scores['frame'], scores['subop_score']):
    ours.setdefault(ep, {})[fr] = s
for ep, frames in by_ep.items():
    L = len(frames)
    d = np.array([min(i + W, L - 1) - i for i in range(L)])
    r = np.array([sum(k * pk for k, pk in enumerate(frames[i])) for i in range(L)])
    v = np.clip((np.array([g_of(x / f) for x in d]) - r) / np.maximum(d, 1), 0, 1)
    agg = np.convolve(v, np.ones(W), 'full')[:L] / np.convolve(np.ones(L), np.ones(W), 'full')[:L]
    S = agg.copy()
    for j in range(L - 1, 1, -1):
        if not no_discount:
            S[j - 1] = agg[j - 1] + lam * S[j]
    got = np.array([ours[ep][i] for i in range(L)])
    worst = max(worst, float(np.abs(got - S).max()))
stall = [ours['demo_3'][i] for i in range(10, 25)]
calm = [ours['demo_1'][i] for i in range(len(ours['demo_1']))]
print(json.dumps({'max_abs_diff': worst, 'stall_min': min(stall), 'calm_max': max(calm),
                  'discount': find(settings, 'discount')}))
"#;

#[test]
fn scores_from_probabilities_and_embeddings_match_numpy_and_drive_prune() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos.hdf5");
    std::fs::copy(testdata("robomimic_small.hdf5"), &data).unwrap();
    let (probs, emb) = (dir.path().join("probs.parquet"), dir.path().join("emb.parquet"));
    python_snippet(MAKE_INPUTS, &[s(&data), s(&probs), s(&emb)]).ok();
    let table = dir.path().join("scores.parquet");
    let summary = cli(&[
        "score",
        s(&data),
        "--out",
        s(&table),
        "--probs",
        s(&probs),
        "--embeddings",
        s(&emb),
        "--clusters",
        "4",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(summary["rows"].as_u64(), Some(557));
    assert_eq!(summary["episodes_scored"].as_u64(), Some(12));
    let check = python_snippet(CHECK_SUBOP, &[s(&probs), s(&table)]).ok().json();
    assert!(check["max_abs_diff"].as_f64().unwrap() < 1e-9, "{check}");
    assert!(check["stall_min"].as_f64().unwrap() > check["calm_max"].as_f64().unwrap() + 0.05, "{check}");
    assert_eq!(check["calm_max"].as_f64(), Some(0.0), "a perfect model scores 0: {check}");
    assert_eq!(check["discount"], true, "{check}");

    // --no-discount (the reference OXE scorer's --no_discount): the trailing mean alone, and
    // the setting recorded.
    let undiscounted = dir.path().join("undiscounted.parquet");
    cli(&[
        "score",
        s(&data),
        "--out",
        s(&undiscounted),
        "--probs",
        s(&probs),
        "--embeddings",
        s(&emb),
        "--clusters",
        "4",
        "--no-discount",
        "--quiet",
    ])
    .ok();
    let flat = python_snippet(CHECK_SUBOP, &[s(&probs), s(&undiscounted), "no_discount"]).ok().json();
    assert!(flat["max_abs_diff"].as_f64().unwrap() < 1e-9, "{flat}");
    assert_eq!(flat["discount"], false, "{flat}");
    assert!(flat["stall_min"].as_f64().unwrap() < check["stall_min"].as_f64().unwrap(), "{flat} vs {check}");

    // Dedup: exactly one of the two copies of the shared chunk is a near-duplicate, and it
    // names the other as its most similar chunk.
    let dedup = python_snippet(
        r#"
import sys, json, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1]).to_pydict()
hi = sorted({(e, c) for e, c, m in zip(t['episode'], t['dedup_chunk'], t['dedup_max_sim']) if m is not None and m > 0.99})
sim = sorted({s for e, c, s in zip(t['episode'], t['dedup_chunk'], t['dedup_most_similar']) if (e, c) in hi})
print(json.dumps({'flagged': hi, 'most_similar': sim, 'columns': list(t.keys())}))
"#,
        &[s(&table)],
    )
    .ok()
    .json();
    let flagged = dedup["flagged"].as_array().unwrap();
    assert_eq!(flagged.len(), 1, "{dedup}");
    let first = flagged[0][0].as_str().unwrap();
    assert!(first == "demo_0" || first == "demo_5", "{dedup}");
    let other = if first == "demo_0" { "demo_5-0-40" } else { "demo_0-0-40" };
    assert_eq!(dedup["most_similar"], serde_json::json!([other]));
    assert!(dedup["columns"].as_array().unwrap().iter().any(|c| c == "window_score"));

    // --write-native: a copy with the scores in the reference layout, which prune reads back
    // to the same plan as the table.
    let native = dir.path().join("native.hdf5");
    cli(&[
        "score",
        s(&data),
        "--out",
        s(&dir.path().join("again.parquet")),
        "--probs",
        s(&probs),
        "--embeddings",
        s(&emb),
        "--clusters",
        "4",
        "--write-native",
        s(&native),
    ])
    .ok();
    let same = python_snippet(
        r#"
import sys, json, h5py, numpy as np, pyarrow.parquet as pq
f, t = h5py.File(sys.argv[1], 'r'), pq.read_table(sys.argv[2]).to_pydict()
worst, rows = 0.0, 0
for e, fr, v in zip(t['episode'], t['frame'], t['subop_score']):
    worst = max(worst, abs(f['data'][e]['subop_score'][fr] - v)); rows += 1
idx = f['data/demo_0/max_sim_idx'][()]
print(json.dumps({'worst': worst, 'rows': rows, 'idx_dtype': str(idx.dtype), 'idx': idx.tolist(),
                  'sim_dtype': str(f['data/demo_0/max_sim'].dtype)}))
"#,
        &[s(&native), s(&table)],
    )
    .ok()
    .json();
    assert_eq!(same["worst"].as_f64(), Some(0.0), "{same}");
    assert_eq!(same["rows"].as_u64(), Some(557));
    assert_eq!(same["idx_dtype"], "int64");
    assert_eq!(same["idx"], serde_json::json!([[0, 40], [40, 50]]));
    let thresholds = ["--subop-threshold", "0.2", "--dedup-threshold", "0.99", "--json"];
    let (n_out, t_out) = (dir.path().join("n.hdf5"), dir.path().join("t.hdf5"));
    let mut from_native = vec!["prune", s(&native), s(&n_out)];
    from_native.extend_from_slice(&thresholds);
    let mut from_table = vec!["prune", s(&data), s(&t_out), "--scores", s(&table)];
    from_table.extend_from_slice(&thresholds);
    let (a, b) = (cli(&from_native).ok().json(), cli(&from_table).ok().json());
    assert_eq!(a["transitions_kept"], b["transitions_kept"]);
    assert_eq!(a["episodes_out"], b["episodes_out"]);

    // The computed table drives prune: the stall goes, every sample keeps its window.
    let out = dir.path().join("pruned.hdf5");
    let pruned = cli(&[
        "prune",
        s(&data),
        s(&out),
        "--scores",
        s(&table),
        "--subop-threshold",
        "0.2",
        "--dedup-threshold",
        "0.99",
        "--json",
    ])
    .ok()
    .json();
    assert!(pruned["removed_suboptimal"].as_u64().unwrap() >= 15, "{pruned}");
    assert_eq!(
        pruned["removed_duplicate"].as_u64().unwrap() + pruned["removed_both"].as_u64().unwrap(),
        40,
        "{pruned}"
    );
    h5py_check(&["check-prune", s(&data), s(&out), "--history", "1", "--horizon", "1"]).ok();
}

#[test]
fn incomplete_external_tables_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = testdata("robomimic_small.hdf5");
    let probs = dir.path().join("short.parquet");
    let code = "import sys, pyarrow as pa, pyarrow.parquet as pq\n\
                pq.write_table(pa.table({'episode': ['demo_0'], 'frame': [0], 'probs': [[1.0, 0, 0, 0, 0]]}), sys.argv[1])";
    python_snippet(code, &[s(&probs)]).ok();
    let run = cli(&["score", s(&data), "--out", s(&dir.path().join("o.parquet")), "--probs", s(&probs)]);
    assert_ne!(run.status, 0);
    assert!(
        run.stderr.contains("short.parquet") && run.stderr.contains("episode demo_0: no probabilities for frame 1"),
        "{}",
        run.stderr
    );
    let emb = dir.path().join("emb.parquet");
    let code = "import sys, pyarrow as pa, pyarrow.parquet as pq\n\
                pq.write_table(pa.table({'episode': ['demo_0'], 'start': [5], 'embedding': [[1.0, 2.0]]}), sys.argv[1])";
    python_snippet(code, &[s(&emb)]).ok();
    let run = cli(&["score", s(&data), "--out", s(&dir.path().join("o.parquet")), "--embeddings", s(&emb)]);
    assert_ne!(run.status, 0);
    assert!(run.stderr.contains("no embedding for the chunk starting at frame 0"), "{}", run.stderr);
    assert!(!dir.path().join("o.parquet").exists());
}

/// The same chunk embeddings as a `.npy` array (one row per chunk, episodes in dataset order:
/// demo_N by N, not h5py's alphabetical order) give the same dedup as the Parquet table; a row
/// count that does not match the dataset's chunks is an error naming both.
#[test]
fn embeddings_from_npy_in_dataset_order_match_the_parquet_table() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos.hdf5");
    std::fs::copy(testdata("robomimic_small.hdf5"), &data).unwrap();
    let (probs, emb, npy) =
        (dir.path().join("probs.parquet"), dir.path().join("emb.parquet"), dir.path().join("emb.npy"));
    python_snippet(MAKE_INPUTS, &[s(&data), s(&probs), s(&emb)]).ok();
    python_snippet(
        r#"
import sys, numpy as np, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1]).to_pydict()
rows = sorted(zip(t['episode'], t['start'], t['embedding']), key=lambda r: (int(r[0].split('_')[1]), r[1]))
np.save(sys.argv[2], np.array([r[2] for r in rows], dtype=np.float32))
"#,
        &[s(&emb), s(&npy)],
    )
    .ok();
    let run = |embeddings: &std::path::Path, out: &str| {
        let table = dir.path().join(out);
        cli(&[
            "score",
            s(&data),
            "--out",
            s(&table),
            "--probs",
            s(&probs),
            "--embeddings",
            s(embeddings),
            "--clusters",
            "4",
            "--quiet",
        ])
        .ok();
        python_snippet(
            "import sys, json, pyarrow.parquet as pq; t = pq.read_table(sys.argv[1]).to_pydict(); print(json.dumps([t['dedup_max_sim'], t['dedup_most_similar']]))",
            &[s(&table)],
        )
        .ok()
        .json()
    };
    // The Parquet table holds float32 values widened to float64, as np.float32 rows are.
    let (from_table, from_npy) = (run(&emb, "a.parquet"), run(&npy, "b.parquet"));
    assert_eq!(from_table, from_npy);
    assert!(
        from_npy[0].as_array().unwrap().iter().any(|v| v.as_f64().is_some_and(|m| m > 0.99)),
        "the shared chunk is found"
    );

    let short = dir.path().join("short.npy");
    python_snippet("import sys, numpy as np; np.save(sys.argv[1], np.zeros((5, 64)))", &[s(&short)]).ok();
    let out = dir.path().join("c.parquet");
    let failed = cli(&["score", s(&data), "--out", s(&out), "--embeddings", s(&short), "--quiet"]);
    assert_eq!(failed.status, 1);
    assert!(failed.stderr.contains("5 rows, but the dataset has 23 chunks of 40 steps"), "{}", failed.stderr);
    assert!(!out.exists());
}
