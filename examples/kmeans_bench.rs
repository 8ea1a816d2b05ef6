//! Times the dedup engine on a float32 matrix: `spherical_kmeans` then
//! `max_similarity_to_earlier`, and prints one JSON line with the timings and a few numbers to
//! compare with another implementation (bench/kmeans_faiss.py does the same with faiss).
//!
//!   cargo run --release --example kmeans_bench -- data.npy --k 1000 --iterations 20 --seed 1234
//!
//! The input is a 2-D `.npy` file of little-endian float32 (`<f4`) in C order; rows are used as
//! they are (bench/run_kmeans_bench.sh writes unit vectors).

use scizor_convert::curation::dedup::{max_similarity_to_earlier, spherical_kmeans_with_stats};
use std::fs::File;
use std::io::{BufReader, Read};
use std::time::Instant;

/// Reads a 2-D `<f4` C-order `.npy` file (format versions 1 to 3) row by row.
fn read_npy(path: &str) -> Result<Vec<Vec<f32>>, String> {
    let mut f = BufReader::with_capacity(1 << 22, File::open(path).map_err(|e| format!("{path}: {e}"))?);
    let mut magic = [0u8; 8];
    f.read_exact(&mut magic).map_err(|e| format!("{path}: {e}"))?;
    if &magic[..6] != b"\x93NUMPY" {
        return Err(format!("{path}: not a .npy file"));
    }
    let header_len = match magic[6] {
        1 => {
            let mut b = [0u8; 2];
            f.read_exact(&mut b).map_err(|e| e.to_string())?;
            u16::from_le_bytes(b) as usize
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            f.read_exact(&mut b).map_err(|e| e.to_string())?;
            u32::from_le_bytes(b) as usize
        }
        v => return Err(format!("{path}: .npy format version {v} is not supported")),
    };
    let mut header = vec![0u8; header_len];
    f.read_exact(&mut header).map_err(|e| e.to_string())?;
    let header = String::from_utf8_lossy(&header).into_owned();
    let field = |key: &str| -> Result<&str, String> {
        let at = header.find(&format!("'{key}'")).ok_or_else(|| format!("{path}: header has no '{key}': {header}"))?;
        let rest = header[at + key.len() + 2..].trim_start();
        rest.strip_prefix(':').map(str::trim_start).ok_or_else(|| format!("{path}: bad header: {header}"))
    };
    let descr = field("descr")?;
    if !(descr.starts_with("'<f4'") || descr.starts_with("\"<f4\"")) {
        return Err(format!("{path}: dtype {descr:.8} is not '<f4'"));
    }
    if !field("fortran_order")?.starts_with("False") {
        return Err(format!("{path}: Fortran order is not supported"));
    }
    let shape = field("shape")?;
    let shape = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| format!("{path}: bad shape in {header}"))?;
    let dims: Vec<usize> = shape
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("{path}: bad shape {shape}")))
        .collect::<Result<_, _>>()?;
    let [rows, cols] = dims[..] else {
        return Err(format!("{path}: expected a 2-D array, shape ({shape})"));
    };
    let mut bytes = vec![0u8; cols * 4];
    let mut out = Vec::with_capacity(rows);
    for r in 0..rows {
        f.read_exact(&mut bytes).map_err(|e| format!("{path}: row {r}: {e}"))?;
        out.push(bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect::<Vec<f32>>());
    }
    Ok(out)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: kmeans_bench DATA.npy [--k K] [--iterations N] [--seed S]";
    let mut path = None;
    let (mut k, mut iterations, mut seed) = (1000usize, 20usize, 1234u64);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value =
            || it.next().unwrap_or_else(|| panic!("{usage}")).parse::<u64>().unwrap_or_else(|_| panic!("{usage}"));
        match a.as_str() {
            "--k" => k = value() as usize,
            "--iterations" => iterations = value() as usize,
            "--seed" => seed = value(),
            "-h" | "--help" => {
                println!("{usage}");
                return;
            }
            p if path.is_none() => path = Some(p.to_string()),
            _ => panic!("{usage}"),
        }
    }
    let path = path.unwrap_or_else(|| panic!("{usage}"));

    let t = Instant::now();
    let x = read_npy(&path).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let load_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let (clustering, stats) = spherical_kmeans_with_stats(&x, k, iterations, seed);
    let kmeans_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let sims = max_similarity_to_earlier(&x, &clustering, seed);
    let maxsim_s = t.elapsed().as_secs_f64();

    // Mean cosine of each point to its assigned centroid (the final centroids).
    let n = x.len().max(1) as f64;
    let objective: f64 = x
        .iter()
        .zip(&clustering.assignment)
        .map(|(p, c)| p.iter().zip(&clustering.centroids[*c]).map(|(a, b)| *a as f64 * *b as f64).sum::<f64>())
        .sum::<f64>()
        / n;
    let mut sizes = vec![0usize; clustering.centroids.len()];
    clustering.assignment.iter().for_each(|c| sizes[*c] += 1);
    let finite: Vec<f64> = sims.iter().map(|s| s.max_sim).filter(|v| !v.is_nan()).collect();
    let above = |t: f64| finite.iter().filter(|v| **v > t).count();
    println!(
        "{{\"tool\": \"scizor-convert\", \"n\": {}, \"d\": {}, \"k\": {}, \"iterations\": {iterations}, \"seed\": {seed}, \"threads\": {}, \
         \"load_s\": {load_s:.3}, \"kmeans_s\": {kmeans_s:.3}, \"seeding_s\": {:.3}, \"lloyd_s\": {:.3}, \"iterations_run\": {}, \"s_per_iteration\": {:.3}, \"maxsim_s\": {maxsim_s:.3}, \"compute_s\": {:.3}, \
         \"objective\": {objective:.6}, \"empty_clusters\": {}, \"singletons\": {}, \"mean_max_sim\": {:.6}, \"max_sim_gt_0.99\": {}, \"max_sim_gt_0.95\": {}}}",
        x.len(),
        x.first().map(Vec::len).unwrap_or(0),
        clustering.centroids.len(),
        rayon::current_num_threads(),
        stats.seeding_seconds,
        stats.lloyd_seconds,
        stats.iterations_run.map_or("null".to_string(), |r| r.to_string()),
        stats.lloyd_seconds / stats.iterations_run.unwrap_or(iterations).max(1) as f64,
        kmeans_s + maxsim_s,
        sizes.iter().filter(|s| **s == 0).count(),
        sizes.iter().filter(|s| **s == 1).count(),
        finite.iter().sum::<f64>() / finite.len().max(1) as f64,
        above(0.99),
        above(0.95),
    );
}
