//! Camera frames as the model sees them: resized to a small square and kept as bytes (12 KB a
//! frame at 64 px), so a whole dataset's frames fit in memory for training.

use rayon::prelude::*;
use scizor_episode::{Column, DriverError, Source};

/// One episode's frames, `size` x `size` x 3, row-major, uint8.
#[derive(Clone, Debug)]
pub struct EpisodeFrames {
    pub size: usize,
    pub frames: Vec<Vec<u8>>,
}

/// Area-average resize of an H x W x C uint8 image to size x size x 3 (the first three
/// channels; a single channel is repeated).
pub fn resize(image: &[u8], height: usize, width: usize, channels: usize, size: usize) -> Vec<u8> {
    let mut out = vec![0u8; size * size * 3];
    for oy in 0..size {
        let (y0, y1) = (oy * height / size, ((oy + 1) * height).div_ceil(size).max(oy * height / size + 1));
        for ox in 0..size {
            let (x0, x1) = (ox * width / size, ((ox + 1) * width).div_ceil(size).max(ox * width / size + 1));
            for c in 0..3 {
                let source_channel = c.min(channels - 1);
                let mut sum = 0u32;
                for y in y0..y1.min(height) {
                    for x in x0..x1.min(width) {
                        sum += image[(y * width + x) * channels + source_channel] as u32;
                    }
                }
                let n = ((y1.min(height) - y0) * (x1.min(width) - x0)).max(1) as u32;
                out[(oy * size + ox) * 3 + c] = ((sum + n / 2) / n) as u8;
            }
        }
    }
    out
}

/// Reads one camera of one episode and resizes every frame.
pub fn read_episode_frames(
    source: &dyn Source,
    index: usize,
    camera: &str,
    size: usize,
) -> Result<EpisodeFrames, DriverError> {
    let mut sized = read_episode_frames_sized(source, index, camera, &[size])?;
    Ok(sized.remove(0))
}

/// Reads one camera of one episode once and resizes every frame to each of `sizes` (the
/// progress model's input and the thumbnails), decoding each frame only once.
pub fn read_episode_frames_sized(
    source: &dyn Source,
    index: usize,
    camera: &str,
    sizes: &[usize],
) -> Result<Vec<EpisodeFrames>, DriverError> {
    let per_frame = map_camera_frames(source, index, camera, None, |image, [h, w, c]| {
        Ok(sizes.iter().map(|s| resize(image, h, w, c, *s)).collect::<Vec<_>>())
    })?;
    let mut out: Vec<EpisodeFrames> =
        sizes.iter().map(|s| EpisodeFrames { size: *s, frames: Vec::with_capacity(per_frame.len()) }).collect();
    for frame in per_frame {
        for (slot, resized) in out.iter_mut().zip(frame) {
            slot.frames.push(resized);
        }
    }
    Ok(out)
}

/// Decodes frames of one camera of one episode, whatever the column holds (raw uint8 H x W x C
/// tensors, encoded JPEG / PNG, frames of a video file), and hands each to `each` as pixels
/// with its `[height, width, channels]`: in parallel, or for a video in decoding order as each
/// frame is decoded. `frames` picks steps (all when None); only
/// those are decoded. The one place that knows how a camera column becomes pixels: the
/// progress model's inputs and the report's thumbnails both read through it.
pub fn map_camera_frames<T: Send>(
    source: &dyn Source,
    index: usize,
    camera: &str,
    frames: Option<&[usize]>,
    each: impl Fn(&[u8], [usize; 3]) -> Result<T, String> + Sync,
) -> Result<Vec<T>, DriverError> {
    crate::supervise::reading_episode(&source.episodes()[index].key);
    let episode = source.read_columns(index, &[camera])?;
    let key = &source.episodes()[index].key;
    let fail = |message: String| DriverError::new(&source.info().path, message).episode(key.clone()).key(camera);
    let Some(column) = episode.steps.get(camera) else {
        return Err(fail("the camera column was not read".into()));
    };
    let len = column.len();
    let picked: Vec<usize> = match frames {
        Some(frames) => frames.to_vec(),
        None => (0..len).collect(),
    };
    if let Some(missing) = picked.iter().find(|f| **f >= len) {
        return Err(fail(format!("frame {missing} is missing (the camera has {len} frames)")));
    }
    match column {
        Column::EncodedImages { frames, .. } => picked
            .par_iter()
            .map(|&f| {
                let image =
                    image::load_from_memory(&frames[f]).map_err(|e| format!("cannot decode image {f}: {e}"))?.to_rgb8();
                let (w, h) = image.dimensions();
                each(image.as_raw(), [h as usize, w as usize, 3])
            })
            .collect::<Result<Vec<_>, String>>()
            .map_err(fail),
        Column::VideoFrames { file, timestamps } => {
            // Decoded as a stream, each frame handed to `each` as soon as it is decoded: memory
            // holds one full-size frame, not the episode's (a 1,000-frame 720p episode is 2.8 GB).
            let wanted: Vec<f64> = picked.iter().map(|&f| timestamps[f]).collect();
            let mut out: Vec<Option<T>> = std::iter::repeat_with(|| None).take(wanted.len()).collect();
            let mut failed = None;
            scizor_video::decode_each(file, &wanted, scizor_video::DEFAULT_TOLERANCE_S, |i, frame| {
                match each(&frame.data, [frame.height as usize, frame.width as usize, 3]) {
                    Ok(value) => out[i] = Some(value),
                    Err(message) if failed.is_none() => failed = Some(message),
                    Err(_) => {}
                }
                Ok(())
            })
            .map_err(|e| DriverError::new(file, e.to_string()).episode(key.clone()).key(camera))?;
            if let Some(message) = failed {
                return Err(fail(message));
            }
            out.into_iter()
                .enumerate()
                .map(|(i, v)| v.ok_or_else(|| fail(format!("{} gave no frame for {} s", file.display(), wanted[i]))))
                .collect()
        }
        Column::Numeric(col) => {
            let [h, w, c] = col.step_shape[..] else {
                return Err(fail(format!("image shape {:?} is not H x W x C", col.step_shape)));
            };
            if col.dtype != scizor_episode::DType::U8 || c == 0 {
                return Err(fail(format!(
                    "camera frames must be uint8 H x W x C, found {} {:?}",
                    col.dtype, col.step_shape
                )));
            }
            picked
                .par_iter()
                .map(|&f| each(col.step(f).expect("frame index checked against the length"), [h, w, c]))
                .collect::<Result<_, _>>()
                .map_err(fail)
        }
        Column::Text(_) => Err(fail("a text column is not a camera".into())),
    }
}

/// Every camera feature of the dataset (raw or encoded frames), in `info` order.
pub fn cameras(source: &dyn Source) -> Vec<&str> {
    source.info().features.iter().filter(|f| f.kind.is_camera()).map(|f| f.key.as_str()).collect()
}

/// The camera the model watches: the one the input's driver names (`DatasetInfo::roles`),
/// else the first camera feature.
pub fn default_camera(source: &dyn Source) -> Option<String> {
    let info = source.info();
    let named =
        info.roles.camera.as_deref().filter(|k| info.features.iter().any(|f| f.key == *k && f.kind.is_camera()));
    named.or_else(|| cameras(source).first().copied()).map(str::to_string)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_averages_areas() {
        // 4 x 4 single-channel image of 2 x 2 blocks -> 2 x 2, each block's mean.
        let image = [0u8, 0, 100, 100, 0, 0, 100, 100, 50, 50, 200, 200, 50, 50, 200, 200];
        let out = resize(&image, 4, 4, 1, 2);
        assert_eq!(out, vec![0, 0, 0, 100, 100, 100, 50, 50, 50, 200, 200, 200]);
        let rgb: Vec<u8> = (0..84 * 84 * 3).map(|i| (i % 251) as u8).collect();
        assert_eq!(resize(&rgb, 84, 84, 3, 32).len(), 32 * 32 * 3);
    }
}
