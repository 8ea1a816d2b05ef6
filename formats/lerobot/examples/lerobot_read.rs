//! Reads a LeRobot dataset the way a training loader does: every episode's rows and every
//! camera frame decoded to RGB (lerobot's timestamp rule), episodes in parallel. Prints one
//! JSON line with the counts and the time; bench/run_lerobot_bench.sh runs it beside lerobot's
//! own loader.
//!
//!     cargo run --release -p scizor-lerobot --example lerobot_read -- ROOT

use std::time::Instant;

use rayon::prelude::*;
use scizor_episode::{Column, OpenOptions, Source};
use scizor_lerobot::LeRobotSource;

fn main() {
    let Some(root) = std::env::args().nth(1) else {
        eprintln!("usage: lerobot_read ROOT");
        std::process::exit(2);
    };
    let start = Instant::now();
    let source = match LeRobotSource::open(root.as_ref(), &OpenOptions::default()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    let counts: Result<Vec<(usize, usize, u64)>, String> = (0..source.episodes().len())
        .into_par_iter()
        .map(|i| {
            let episode = source.read_episode(i).map_err(|e| e.to_string())?;
            let mut frames = 0;
            let mut checksum = 0u64;
            for column in episode.steps.values() {
                if let Column::VideoFrames { file, timestamps } = column {
                    let (_, pixels) = scizor_video::decode_rgb(file, timestamps).map_err(|e| e.to_string())?;
                    frames += timestamps.len();
                    checksum = checksum.wrapping_add(pixels.iter().step_by(4099).map(|&b| b as u64).sum::<u64>());
                }
            }
            Ok((episode.len, frames, checksum))
        })
        .collect();
    match counts {
        Ok(counts) => {
            let rows: usize = counts.iter().map(|c| c.0).sum();
            let frames: usize = counts.iter().map(|c| c.1).sum();
            let checksum = counts.iter().fold(0u64, |a, c| a.wrapping_add(c.2));
            println!(
                "{{\"rows\": {rows}, \"camera_frames_decoded\": {frames}, \"seconds\": {:.3}, \"checksum\": {checksum}}}",
                start.elapsed().as_secs_f64()
            );
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
