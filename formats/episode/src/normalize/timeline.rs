//! The common time base: fixed-length windows measured in control steps, and
//! resampling of irregular streams onto a fixed-rate grid.
//!
//! The SCIZOR reference compares trajectories in windows of `T_g = 2` seconds,
//! `W = int(T_g * f)` steps at control frequency `f`, deduplicates in
//! non-overlapping chunks and embeds 8 frames per chunk picked with
//! `numpy.linspace(0, n - 1, 8, dtype=int)`. The functions here reproduce
//! that arithmetic exactly so that window boundaries match the reference
//! step for step.

use std::ops::Range;

use super::{NormalizeError, NormalizeResult};

/// Length of the SCIZOR comparison window in seconds (`T_g`).
pub const WINDOW_SECONDS: f64 = 2.0;

/// Frames the reference embeds per chunk.
pub const FRAMES_PER_CHUNK: usize = 8;

/// The reference computes window statistics that need at least two steps.
pub const MIN_WINDOW_STEPS: usize = 2;

const NANOS_PER_SECOND: f64 = 1e9;

fn check_frequency(fps: f64) -> NormalizeResult<f64> {
    if fps.is_finite() && fps > 0.0 {
        Ok(fps)
    } else {
        Err(NormalizeError::InvalidFrequency { fps })
    }
}

/// Whole control steps in `seconds` at `fps`: the truncation `int(seconds *
/// fps)` of the reference, with the same `f64` product, so e.g. 2 s at
/// 3.75 Hz is 7 steps, not 8.
pub fn steps_for_seconds(seconds: f64, fps: f64) -> NormalizeResult<usize> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(NormalizeError::InvalidDuration { seconds });
    }
    check_frequency(fps)?;
    let steps = seconds * fps;
    // usize::MAX as f64 rounds up to 2^64, so `>=` rejects exactly the
    // products that do not fit.
    if steps >= usize::MAX as f64 {
        return Err(NormalizeError::StepCountOverflow { seconds, fps });
    }
    Ok(steps.trunc() as usize)
}

/// Steps in the 2 s SCIZOR window at `fps`; fewer than 2 steps (below 1 Hz)
/// is an error because the reference breaks for such windows.
pub fn window_steps(fps: f64) -> NormalizeResult<usize> {
    let steps = steps_for_seconds(WINDOW_SECONDS, fps)?;
    if steps < MIN_WINDOW_STEPS {
        return Err(NormalizeError::WindowTooShort { fps, steps });
    }
    Ok(steps)
}

/// Non-overlapping chunks `[s, min(s + chunk_steps, len))` for `s = 0,
/// chunk_steps, 2 * chunk_steps, ...`; the last chunk may be shorter, as in
/// the reference's deduplication pass.
pub fn dedup_chunks(len: usize, chunk_steps: usize) -> NormalizeResult<Vec<Range<usize>>> {
    if chunk_steps == 0 {
        return Err(NormalizeError::ZeroChunkSteps);
    }
    Ok((0..len).step_by(chunk_steps).map(|start| start..start.saturating_add(chunk_steps).min(len)).collect())
}

/// The 8 frame offsets within a chunk of `chunk_len` steps, exactly as
/// `numpy.linspace(0, chunk_len - 1, 8, dtype=int)` computes them: `step =
/// (n - 1) / 7` in `f64`, offset `j` is `trunc(j * step)` and the last is
/// `n - 1` (numpy pins the endpoint). Offsets repeat when the chunk has fewer
/// than 8 steps.
pub fn chunk_frame_indices(chunk_len: usize) -> NormalizeResult<[usize; FRAMES_PER_CHUNK]> {
    let last = chunk_len.checked_sub(1).ok_or(NormalizeError::EmptyChunk)?;
    let step = last as f64 / (FRAMES_PER_CHUNK - 1) as f64;
    let mut indices = [last; FRAMES_PER_CHUNK];
    for (j, index) in indices.iter_mut().enumerate().take(FRAMES_PER_CHUNK - 1) {
        *index = (j as f64 * step).trunc() as usize;
    }
    Ok(indices)
}

/// Tick times of a `fps` grid in `[start_ns, end_ns)`.
///
/// Tick `k` is `start_ns + round(k * 1e9 / fps)`, computed from `k` directly
/// rather than by adding a rounded period, so an hour at 30 Hz ends exactly on
/// the hour instead of drifting by the accumulated rounding. Frequencies above
/// 1 GHz are rejected because their ticks would repeat on a nanosecond grid.
pub fn grid_ticks(start_ns: i64, end_ns: i64, fps: f64) -> NormalizeResult<Vec<i64>> {
    check_frequency(fps)?;
    if fps > NANOS_PER_SECOND {
        return Err(NormalizeError::FrequencyTooHighForNanoseconds { fps });
    }
    let mut ticks = Vec::new();
    for k in 0_u64.. {
        let offset = (k as f64 * NANOS_PER_SECOND / fps).round();
        // i64::MAX as f64 is 2^63, itself out of range, hence `>=`.
        if offset >= i64::MAX as f64 {
            break;
        }
        match start_ns.checked_add(offset as i64) {
            Some(tick) if tick < end_ns => ticks.push(tick),
            _ => break,
        }
    }
    Ok(ticks)
}

/// Which sample each grid tick uses, and where the grid has no data.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Alignment {
    /// Per tick, the index of the sample it takes, or `None` when no sample is
    /// recent enough.
    pub indices: Vec<Option<usize>>,
    /// Maximal runs of consecutive ticks (as tick index ranges) with `None`,
    /// so callers can cut or report recordings with dropouts.
    pub gaps: Vec<Range<usize>>,
}

/// Index of the first element smaller than its predecessor.
fn first_descent(values: &[i64]) -> Option<usize> {
    values.windows(2).position(|pair| pair[1] < pair[0]).map(|index| index + 1)
}

/// Sample-and-hold alignment of a sorted sample stream onto ticks.
///
/// Each tick takes the latest sample with `time <= tick` (never a future
/// sample: a policy at that tick could not have seen it), and only if
/// `tick - time <= max_age_ns`, so a stalled stream becomes a gap instead of
/// a frozen value. Of duplicate timestamps the last one wins, as it is the
/// latest written. Both inputs must be ascending (duplicates allowed); the
/// scan is a single linear two-pointer pass.
pub fn align_latest(sample_times_ns: &[i64], ticks: &[i64], max_age_ns: i64) -> NormalizeResult<Alignment> {
    if max_age_ns < 0 {
        return Err(NormalizeError::NegativeMaxAge { max_age_ns });
    }
    if let Some(index) = first_descent(sample_times_ns) {
        return Err(NormalizeError::UnsortedTimestamps { quantity: "sample times", index });
    }
    if let Some(index) = first_descent(ticks) {
        return Err(NormalizeError::UnsortedTimestamps { quantity: "grid ticks", index });
    }

    let mut indices = Vec::with_capacity(ticks.len());
    let mut gaps = Vec::new();
    let mut gap_start: Option<usize> = None;
    // Number of samples with time <= the current tick.
    let mut samples_seen = 0;
    for (tick_index, &tick) in ticks.iter().enumerate() {
        while samples_seen < sample_times_ns.len() && sample_times_ns[samples_seen] <= tick {
            samples_seen += 1;
        }
        let chosen = samples_seen.checked_sub(1).filter(|&latest| {
            // i128 so that extreme timestamps cannot overflow the subtraction.
            i128::from(tick) - i128::from(sample_times_ns[latest]) <= i128::from(max_age_ns)
        });
        match (chosen, gap_start) {
            (None, None) => gap_start = Some(tick_index),
            (Some(_), Some(start)) => {
                gaps.push(start..tick_index);
                gap_start = None;
            }
            _ => {}
        }
        indices.push(chosen);
    }
    if let Some(start) = gap_start {
        gaps.push(start..ticks.len());
    }
    Ok(Alignment { indices, gaps })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_truncate_like_python_int() {
        assert_eq!(steps_for_seconds(2.0, 20.0), Ok(40));
        assert_eq!(steps_for_seconds(2.0, 3.0), Ok(6));
        assert_eq!(steps_for_seconds(2.0, 12.5), Ok(25));
        assert_eq!(steps_for_seconds(2.0, 3.75), Ok(7));
        assert_eq!(steps_for_seconds(2.0, 15.0), Ok(30));
        assert_eq!(steps_for_seconds(0.99, 1.0), Ok(0));
        assert_eq!(steps_for_seconds(1.5, 10.0), Ok(15));
        // 0.29 * 100 is 28.999999999999996 in f64, and Python's int() gives 28.
        assert_eq!(steps_for_seconds(0.29, 100.0), Ok(28));
    }

    #[test]
    fn steps_reject_invalid_inputs() {
        assert_eq!(steps_for_seconds(2.0, 0.0), Err(NormalizeError::InvalidFrequency { fps: 0.0 }));
        assert_eq!(steps_for_seconds(2.0, -5.0), Err(NormalizeError::InvalidFrequency { fps: -5.0 }));
        assert!(matches!(steps_for_seconds(2.0, f64::NAN), Err(NormalizeError::InvalidFrequency { .. })));
        assert_eq!(steps_for_seconds(2.0, f64::INFINITY), Err(NormalizeError::InvalidFrequency { fps: f64::INFINITY }));
        assert_eq!(steps_for_seconds(0.0, 20.0), Err(NormalizeError::InvalidDuration { seconds: 0.0 }));
        assert!(matches!(steps_for_seconds(f64::NAN, 20.0), Err(NormalizeError::InvalidDuration { .. })));
        assert_eq!(
            steps_for_seconds(1e200, 1e200),
            Err(NormalizeError::StepCountOverflow { seconds: 1e200, fps: 1e200 })
        );
    }

    #[test]
    fn window_needs_two_steps() {
        assert_eq!(window_steps(20.0), Ok(40));
        assert_eq!(window_steps(3.75), Ok(7));
        assert_eq!(window_steps(1.0), Ok(2));
        let error = window_steps(0.9).unwrap_err();
        assert_eq!(error, NormalizeError::WindowTooShort { fps: 0.9, steps: 1 });
        assert!(error.to_string().contains("0.9 Hz"), "{error}");
        assert_eq!(window_steps(0.25), Err(NormalizeError::WindowTooShort { fps: 0.25, steps: 0 }));
        assert_eq!(window_steps(-1.0), Err(NormalizeError::InvalidFrequency { fps: -1.0 }));
    }

    #[test]
    fn dedup_chunks_tile_the_episode() {
        assert_eq!(dedup_chunks(10, 4), Ok(vec![0..4, 4..8, 8..10]));
        assert_eq!(dedup_chunks(8, 4), Ok(vec![0..4, 4..8]));
        // Single chunks are written as structs: clippy reads `vec![0..3]` as a likely typo.
        assert_eq!(dedup_chunks(3, 40), Ok(vec![Range { start: 0, end: 3 }]));
        assert_eq!(dedup_chunks(3, 1), Ok(vec![0..1, 1..2, 2..3]));
        assert_eq!(dedup_chunks(0, 40), Ok(vec![]));
        assert_eq!(dedup_chunks(5, usize::MAX), Ok(vec![Range { start: 0, end: 5 }]));
        assert_eq!(dedup_chunks(5, 0), Err(NormalizeError::ZeroChunkSteps));
    }

    #[test]
    fn chunk_frames_match_numpy_linspace_truncation() {
        // By hand: step = (n - 1) / 7, idx_j = trunc(j * step), idx_7 = n - 1.
        assert_eq!(chunk_frame_indices(1), Ok([0, 0, 0, 0, 0, 0, 0, 0]));
        // step 1/7: every j * step < 1.
        assert_eq!(chunk_frame_indices(2), Ok([0, 0, 0, 0, 0, 0, 0, 1]));
        // step 6/7: 0, 0.86, 1.71, 2.57, 3.43, 4.29, 5.14 | 6.
        assert_eq!(chunk_frame_indices(7), Ok([0, 0, 1, 2, 3, 4, 5, 6]));
        assert_eq!(chunk_frame_indices(8), Ok([0, 1, 2, 3, 4, 5, 6, 7]));
        // step 8/7: 0, 1.14, 2.29, 3.43, 4.57, 5.71, 6.86 | 8.
        assert_eq!(chunk_frame_indices(9), Ok([0, 1, 2, 3, 4, 5, 6, 8]));
        // step 39/7 = 5.571: 0, 5.57, 11.14, 16.71, 22.29, 27.86, 33.43 | 39.
        assert_eq!(chunk_frame_indices(40), Ok([0, 5, 11, 16, 22, 27, 33, 39]));
        // step 59/7 = 8.429: 0, 8.43, 16.86, 25.29, 33.71, 42.14, 50.57 | 59.
        assert_eq!(chunk_frame_indices(60), Ok([0, 8, 16, 25, 33, 42, 50, 59]));
        // step exactly 2: no truncation surprises on exact multiples.
        assert_eq!(chunk_frame_indices(15), Ok([0, 2, 4, 6, 8, 10, 12, 14]));
        // n = 62: 7 * (61 / 7) is 60.99999999999999 in f64, so only the pinned
        // endpoint gives 61 (step 8.714: 0, 8.71, 17.43, 26.14, 34.86, 43.57, 52.29 | 61).
        assert_eq!(chunk_frame_indices(62), Ok([0, 8, 17, 26, 34, 43, 52, 61]));
        assert_eq!(chunk_frame_indices(0), Err(NormalizeError::EmptyChunk));
    }

    #[test]
    fn grid_ticks_are_exact_and_end_exclusive() {
        assert_eq!(grid_ticks(1_000, 1_000 + 1_000_000_000, 3.0), Ok(vec![1_000, 333_334_333, 666_667_667]));
        assert_eq!(grid_ticks(0, 100_000_000, 30.0), Ok(vec![0, 33_333_333, 66_666_667]));
        // An end exactly on a tick excludes it.
        assert_eq!(grid_ticks(0, 160_000_000, 12.5), Ok(vec![0, 80_000_000]));
        assert_eq!(grid_ticks(0, 160_000_001, 12.5), Ok(vec![0, 80_000_000, 160_000_000]));
        assert_eq!(grid_ticks(-100, 100, 1e9).unwrap().len(), 200);
        let twenty_hz = grid_ticks(5, 5 + 1_000_000_000, 20.0).unwrap();
        assert_eq!(twenty_hz.len(), 20);
        assert_eq!(twenty_hz[19], 5 + 950_000_000);
    }

    #[test]
    fn grid_ticks_do_not_drift_over_an_hour() {
        let hour_ns = 3_600_000_000_000_i64;
        let ticks = grid_ticks(0, hour_ns + 1, 30.0).unwrap();
        assert_eq!(ticks.len(), 108_001);
        assert_eq!(*ticks.last().unwrap(), hour_ns);
        assert_eq!(ticks[30], 1_000_000_000);
        assert_eq!(ticks[100_001], 3_333_366_666_667); // round(100001 * 1e9 / 30)
                                                       // Accumulating a rounded period (33_333_333 ns) would end 36 ms early.
        assert_ne!(*ticks.last().unwrap(), 108_000 * 33_333_333);
    }

    #[test]
    fn grid_ticks_edge_cases() {
        assert_eq!(grid_ticks(10, 10, 20.0), Ok(vec![]));
        assert_eq!(grid_ticks(10, 5, 20.0), Ok(vec![]));
        assert_eq!(grid_ticks(i64::MAX - 10, i64::MAX, 1.0), Ok(vec![i64::MAX - 10]));
        assert_eq!(grid_ticks(0, 10, 0.0), Err(NormalizeError::InvalidFrequency { fps: 0.0 }));
        assert!(matches!(grid_ticks(0, 10, f64::NAN), Err(NormalizeError::InvalidFrequency { .. })));
        assert_eq!(grid_ticks(0, 10, 2e9), Err(NormalizeError::FrequencyTooHighForNanoseconds { fps: 2e9 }));
    }

    #[test]
    fn align_latest_holds_recent_samples_and_reports_gaps() {
        let samples = [0, 100, 100, 250, 600];
        let ticks = [0, 50, 100, 200, 300, 400, 500, 600, 700];
        let alignment = align_latest(&samples, &ticks, 100).unwrap();
        assert_eq!(alignment.indices, vec![Some(0), Some(0), Some(2), Some(2), Some(3), None, None, Some(4), Some(4)]);
        assert_eq!(alignment.gaps, vec![5..7]);

        // max_age 0: only samples exactly on a tick count.
        let exact = align_latest(&samples, &ticks, 0).unwrap();
        assert_eq!(exact.indices, vec![Some(0), None, Some(2), None, None, None, None, Some(4), None]);
        assert_eq!(exact.gaps, vec![1..2, 3..7, 8..9]);
    }

    #[test]
    fn align_latest_never_uses_future_samples() {
        let alignment = align_latest(&[100, 1_000], &[0, 50, 99, 100, 150, 999, 2_000], 60).unwrap();
        assert_eq!(alignment.indices, vec![None, None, None, Some(0), Some(0), None, None]);
        assert_eq!(alignment.gaps, vec![0..3, 5..7]);
    }

    #[test]
    fn align_latest_empty_inputs() {
        let no_samples = align_latest(&[], &[0, 10, 20], 1_000).unwrap();
        assert_eq!(no_samples.indices, vec![None, None, None]);
        assert_eq!(no_samples.gaps, vec![0..3]);
        assert_eq!(align_latest(&[5, 6], &[], 10), Ok(Alignment::default()));
        assert_eq!(align_latest(&[], &[], 10), Ok(Alignment::default()));
    }

    #[test]
    fn align_latest_rejects_bad_inputs_and_survives_extremes() {
        assert_eq!(
            align_latest(&[0, 20, 10], &[0], 5),
            Err(NormalizeError::UnsortedTimestamps { quantity: "sample times", index: 2 })
        );
        assert_eq!(
            align_latest(&[0], &[10, 0], 5),
            Err(NormalizeError::UnsortedTimestamps { quantity: "grid ticks", index: 1 })
        );
        assert_eq!(align_latest(&[0], &[0], -1), Err(NormalizeError::NegativeMaxAge { max_age_ns: -1 }));
        let extreme = align_latest(&[i64::MIN], &[i64::MIN, i64::MAX], i64::MAX).unwrap();
        assert_eq!(extreme.indices, vec![Some(0), None]);
        assert_eq!(extreme.gaps, vec![1..2]);
    }

    #[test]
    fn grid_and_alignment_compose() {
        // A 10 Hz camera with one dropped frame, resampled at 5 Hz.
        let camera = [0, 100_000_000, 200_000_000, 400_000_000, 500_000_000];
        let ticks = grid_ticks(0, 600_000_000, 5.0).unwrap();
        assert_eq!(ticks, vec![0, 200_000_000, 400_000_000]);
        let alignment = align_latest(&camera, &ticks, 50_000_000).unwrap();
        assert_eq!(alignment.indices, vec![Some(0), Some(2), Some(3)]);
        assert!(alignment.gaps.is_empty());
    }
}
