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
    let split = |per_frame: Vec<Vec<Vec<u8>>>| -> Vec<EpisodeFrames> {
        let mut out: Vec<EpisodeFrames> =
            sizes.iter().map(|s| EpisodeFrames { size: *s, frames: Vec::with_capacity(per_frame.len()) }).collect();
        for frame in per_frame {
            for (slot, resized) in out.iter_mut().zip(frame) {
                slot.frames.push(resized);
            }
        }
        out
    };
    let all_sizes = |image: &[u8], h: usize, w: usize, c: usize| -> Vec<Vec<u8>> {
        sizes.iter().map(|s| resize(image, h, w, c, *s)).collect()
    };
    let episode = source.read_columns(index, &[camera])?;
    let key = &source.episodes()[index].key;
    if let Some(Column::EncodedImages { frames, .. }) = episode.steps.get(camera) {
        let decode = |bytes: &Vec<u8>| -> Result<Vec<Vec<u8>>, DriverError> {
            let image = image::load_from_memory(bytes)
                .map_err(|e| {
                    DriverError::new(&source.info().path, format!("cannot decode image: {e}"))
                        .episode(key.clone())
                        .key(camera)
                })?
                .to_rgb8();
            let (w, h) = image.dimensions();
            Ok(all_sizes(image.as_raw(), h as usize, w as usize, 3))
        };
        let frames = frames.par_iter().map(decode).collect::<Result<Vec<_>, _>>()?;
        return Ok(split(frames));
    }
    if let Some(Column::VideoFrames { file, timestamps }) = episode.steps.get(camera) {
        let (shape, pixels) = scizor_video::decode_rgb(file, timestamps)
            .map_err(|e| DriverError::new(file, e.to_string()).episode(key.clone()).key(camera))?;
        let step = shape.iter().product::<usize>();
        let frames = pixels.par_chunks(step.max(1)).map(|p| all_sizes(p, shape[0], shape[1], 3)).collect();
        return Ok(split(frames));
    }
    let Some(Column::Numeric(col)) = episode.steps.get(camera) else {
        return Err(DriverError::new(&source.info().path, "not a numeric image column")
            .episode(key.clone())
            .key(camera));
    };
    let [h, w, c] = col.step_shape[..] else {
        return Err(DriverError::new(
            &source.info().path,
            format!("image shape {:?} is not H x W x C", col.step_shape),
        )
        .episode(key.clone())
        .key(camera));
    };
    if col.dtype != scizor_episode::DType::U8 || c == 0 {
        return Err(DriverError::new(
            &source.info().path,
            format!("camera frames must be uint8 H x W x C, found {} {:?}", col.dtype, col.step_shape),
        )
        .episode(key.clone())
        .key(camera));
    }
    let frames = (0..col.len()).map(|t| all_sizes(col.step(t).unwrap(), h, w, c)).collect();
    Ok(split(frames))
}

/// Every camera feature of the dataset (raw or encoded frames), in `info` order.
pub fn cameras(source: &dyn Source) -> Vec<&str> {
    use scizor_episode::FeatureKind;
    source
        .info()
        .features
        .iter()
        .filter(|f| matches!(f.kind, FeatureKind::RawImage | FeatureKind::EncodedImage | FeatureKind::Video))
        .map(|f| f.key.as_str())
        .collect()
}

/// The camera the model watches: `obs/agentview_image` when present (the reference's choice
/// for robomimic), else the first raw-image feature under `obs/`, else the first at all.
pub fn default_camera(source: &dyn Source) -> Option<String> {
    let images = cameras(source);
    images
        .iter()
        .find(|k| **k == "obs/agentview_image")
        .or_else(|| images.iter().find(|k| k.starts_with("obs/") || k.starts_with("observation/")))
        .or_else(|| images.first())
        .map(|k| k.to_string())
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
