//! Thumbnails of removed runs: a few frames of one camera, downscaled, as PNG.
//!
//! Frames come through the Source trait only: the camera column is read alone, one run at a
//! time, and only the shown frames are decoded, through the progress model's frame reader
//! (raw uint8 H x W x C, JPEG / PNG, or frames of a video).

use image::codecs::png::PngEncoder;
use image::imageops::FilterType;
use image::{ExtendedColorType, ImageEncoder, RgbImage};
use scizor_episode::{DriverError, Source};

use crate::curation::progress::frames::map_camera_frames;

use super::RemovedRun;

/// Thumbnails are downscaled to this width (never upscaled).
pub const THUMB_WIDTH: u32 = 96;

/// One encoded frame.
#[derive(Clone, Debug)]
pub struct Thumbnail {
    pub frame: usize,
    pub width: u32,
    pub height: u32,
    pub png: Vec<u8>,
}

/// The frames shown of one removed run.
#[derive(Clone, Debug)]
pub struct Strip {
    pub run: RemovedRun,
    pub frames: Vec<Thumbnail>,
}

/// The camera to show: `wanted` if given (it must be a raw image feature), else the camera
/// the progress model watches by default.
pub fn pick_camera(source: &dyn Source, wanted: Option<&str>) -> Result<Option<String>, String> {
    let cameras = crate::curation::progress::frames::cameras(source);
    match wanted {
        Some(key) if cameras.contains(&key) => Ok(Some(key.to_string())),
        Some(key) => Err(format!(
            "{}: {key} is not a camera of this dataset (raw image features: {})",
            source.info().path.display(),
            if cameras.is_empty() { "none".to_string() } else { cameras.join(", ") }
        )),
        None => Ok(crate::curation::progress::frames::default_camera(source)),
    }
}

/// The frames to show of a run: start, middle and end (fewer when the run is shorter).
pub fn frames_of(run: &RemovedRun) -> Vec<usize> {
    let mut frames = vec![run.start, run.start + (run.len() - 1) / 2, run.end - 1];
    frames.dedup();
    frames
}

/// Reads and encodes the thumbnails of `runs`, decoding only the frames shown (from raw
/// tensors, encoded images or video alike) and reading each episode's camera once for all of
/// its runs.
pub fn strips(source: &dyn Source, camera: &str, runs: &[RemovedRun]) -> Result<Vec<Strip>, DriverError> {
    let runs: Vec<&RemovedRun> = runs.iter().filter(|r| !r.is_empty()).collect();
    let mut out = Vec::with_capacity(runs.len());
    for same_episode in runs.chunk_by(|a, b| a.episode == b.episode) {
        let shown: Vec<Vec<usize>> = same_episode.iter().map(|r| frames_of(r)).collect();
        let all: Vec<usize> = shown.iter().flatten().copied().collect();
        let mut encoded =
            map_camera_frames(source, same_episode[0].episode, camera, Some(&all), |pixels, [h, w, c]| {
                encode(pixels, &[h, w, c])
            })?
            .into_iter();
        for (run, frames) in same_episode.iter().zip(shown) {
            let frames = frames
                .into_iter()
                .zip(encoded.by_ref())
                .map(|(frame, (width, height, png))| Thumbnail { frame, width, height, png })
                .collect();
            out.push(Strip { run: (*run).clone(), frames });
        }
    }
    Ok(out)
}

/// One H x W x C (C = 1, 3 or 4; or H x W) uint8 frame, downscaled to at most
/// [`THUMB_WIDTH`] wide and encoded as RGB PNG.
pub fn encode(pixels: &[u8], shape: &[usize]) -> Result<(u32, u32, Vec<u8>), String> {
    let (h, w, c) = match shape {
        [h, w] => (*h, *w, 1),
        [h, w, c] if matches!(c, 1 | 3 | 4) => (*h, *w, *c),
        other => return Err(format!("camera frames have shape {other:?}, not H x W x C")),
    };
    if h == 0 || w == 0 || pixels.len() != h * w * c {
        return Err(format!("a camera frame of shape {shape:?} has {} bytes", pixels.len()));
    }
    let rgb: Vec<u8> = match c {
        3 => pixels.to_vec(),
        1 => pixels.iter().flat_map(|v| [*v, *v, *v]).collect(),
        _ => pixels.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
    };
    let image = RgbImage::from_raw(w as u32, h as u32, rgb).ok_or("cannot build the image")?;
    let image = if w as u32 > THUMB_WIDTH {
        let nh = ((h as f64 * THUMB_WIDTH as f64 / w as f64).round() as u32).max(1);
        image::imageops::resize(&image, THUMB_WIDTH, nh, FilterType::Triangle)
    } else {
        image
    };
    let mut png = Vec::new();
    PngEncoder::new(&mut png)
        .write_image(image.as_raw(), image.width(), image.height(), ExtendedColorType::Rgb8)
        .map_err(|e| format!("cannot encode a thumbnail: {e}"))?;
    Ok((image.width(), image.height(), png))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_show_start_middle_and_end() {
        let run = |start, end| RemovedRun { episode: 0, start, end, reasons: 1, context: 0 };
        assert_eq!(frames_of(&run(10, 20)), vec![10, 14, 19]);
        assert_eq!(frames_of(&run(3, 5)), vec![3, 4]);
        assert_eq!(frames_of(&run(7, 8)), vec![7]);
    }

    #[test]
    fn frames_are_downscaled_to_thumbnails() {
        let frame: Vec<u8> = (0..120 * 200 * 3).map(|i| (i % 251) as u8).collect();
        let (w, h, png) = encode(&frame, &[120, 200, 3]).unwrap();
        assert_eq!((w, h), (96, 58));
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let small = encode(&[7u8; 84 * 84], &[84, 84, 1]).unwrap();
        assert_eq!((small.0, small.1), (84, 84), "never upscaled");
        assert!(encode(&[0u8; 10], &[2, 5, 2]).is_err());
    }
}
