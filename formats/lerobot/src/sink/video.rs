//! Video of the output: v3.0 spans into reused source MP4s, v2.1 per-episode files (linked,
//! trimmed or re-encoded), per-episode encoding of foreign frames with lerobot's settings, and
//! stream-copy concatenation at file rollover.

use super::*;

impl LeRobotSink {
    pub(super) fn plan_native_video(
        &mut self,
        src: &LeRobotSource,
        src_meta: &EpisodeMeta,
        key: &str,
        ts_src: &[f64],
        a: usize,
        b: usize,
    ) -> Result<VideoPlan, DriverError> {
        let file = src.video_file(src_meta, key)?;
        if !file.is_file() {
            return Err(DriverError::new(&file, "missing video file")
                .episode(src_meta.episode_index.to_string())
                .key(key.to_string()));
        }
        let fps = self.fps as f64;
        let src_from = match src.info.version {
            Version::V30 => src_meta.videos.get(key).map(|s| s.from_timestamp).unwrap_or(0.0),
            _ => 0.0,
        };
        // The stored float32 time of the first kept frame; canonical data has it at a / fps,
        // which is used exactly so later edits by lerobot (round(from * fps)) land on frames.
        let stored = ts_src.first().copied().unwrap_or(0.0);
        let exact = a as f64 / fps;
        let first = if (stored - exact).abs() < 1e-4 { exact } else { stored };
        Ok(match (self.version, src.info.version) {
            (Version::V30, Version::V30) => {
                let span = &src_meta.videos[key];
                let relative =
                    file.strip_prefix(src.root()).map(|p| p.to_string_lossy().into_owned()).unwrap_or_default();
                VideoPlan::Reuse {
                    source_file: file,
                    relative,
                    from: src_from + first,
                    chunk: span.chunk_index,
                    file: span.file_index,
                }
            }
            (Version::V30, _) => VideoPlan::Append { mp4: file, start: first, temporary: false },
            (Version::V21, Version::V30) => {
                let start_frame = ((src_from + first) * fps).round() as u64;
                VideoPlan::Trim { source_file: file, start_frame, end_frame: start_frame + ts_src.len() as u64 }
            }
            (Version::V21, _) if a > 0 || src_meta.length != b - a => {
                let start_frame = (first * fps).round() as u64;
                VideoPlan::Trim { source_file: file, start_frame, end_frame: start_frame + ts_src.len() as u64 }
            }
            (Version::V21, _) => VideoPlan::Append { mp4: file, start: 0.0, temporary: false },
            (Version::V20, _) => unreachable!("v2.0 is never written"),
        })
    }

    /// The output (chunk, file) of a reused source MP4, linked into the output the first time.
    /// A file is known by its identity, not its path, so the same MP4 reached through two
    /// inputs of a merge (shard outputs hard-linked from one dataset) is placed once; a
    /// different file whose source name is taken (file-000 of a second input) gets the next
    /// free number.
    fn reuse_file(
        &mut self,
        key: &str,
        source_file: &Path,
        relative: &str,
        chunk: i64,
        file: i64,
    ) -> Result<(i64, i64), DriverError> {
        let id = file_identity(source_file)?;
        if let Some((_, chunk, file)) = self.reused.get(&id) {
            return Ok((*chunk, *file));
        }
        let taken = self.reused.values().any(|(r, _, _)| r == relative) || self.root.join(relative).exists();
        let (relative, chunk, file) = if taken {
            let counter = self.video_counter.entry(key.to_string()).or_insert((0, 0));
            let (c, f) = *counter;
            *counter = next_file(c, f);
            let path = fill_template(
                V3_VIDEO_PATH,
                &[
                    ("video_key", TemplateValue::Text(key.into())),
                    ("chunk_index", TemplateValue::Int(c)),
                    ("file_index", TemplateValue::Int(f)),
                ],
            )
            .map_err(|e| DriverError::new(&self.root, e))?;
            (path, c, f)
        } else {
            (relative.to_string(), chunk, file)
        };
        let target = self.root.join(&relative);
        link_or_copy(source_file, &target)?;
        self.note_video_info(key, &target)?;
        self.reused.insert(id, (relative, chunk, file));
        Ok((chunk, file))
    }

    pub(super) fn place_video(
        &mut self,
        pending: &mut Pending,
        key: &str,
        plan: VideoPlan,
        result: Option<Encoded>,
    ) -> Result<(), DriverError> {
        let episode_index = pending.meta.episode_index;
        let n = pending.frames as f64 / self.fps as f64;
        if let Some(enc) = &result {
            if let Some(s) = &enc.stats {
                pending.stats.insert(key.to_string(), s.clone());
            }
        }
        match (self.version, plan, result) {
            (_, VideoPlan::Reuse { source_file, relative, from, chunk, file }, _) => {
                let (chunk, file) = self.reuse_file(key, &source_file, &relative, chunk, file)?;
                pending.meta.videos.insert(
                    key.to_string(),
                    meta::VideoSpan {
                        chunk_index: chunk,
                        file_index: file,
                        from_timestamp: from,
                        to_timestamp: from + n,
                    },
                );
                // Keep our own new files from colliding with reused ones.
                let counter = self.video_counter.entry(key.to_string()).or_insert((0, 0));
                if (chunk, file) >= *counter {
                    *counter = next_file(chunk, file);
                }
            }
            (Version::V30, VideoPlan::Append { mp4, start, temporary }, None) => {
                self.append_v3(pending, key, &mp4, start, temporary, n)?;
            }
            (Version::V30, _, Some(enc)) => {
                self.append_v3(pending, key, &enc.mp4, enc.start, enc.temporary, n)?;
            }
            (_, VideoPlan::Append { mp4, .. }, None) => {
                let target = self.v2_video_path(episode_index, key)?;
                link_or_copy(&mp4, &target)?;
                self.note_video_info(key, &target)?;
            }
            (_, _, Some(enc)) => {
                let target = self.v2_video_path(episode_index, key)?;
                if let Some(dir) = target.parent() {
                    fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
                }
                fs::rename(&enc.mp4, &target).map_err(|e| io_error(&target, "cannot move the encoded video", e))?;
                self.note_video_info(key, &target)?;
            }
            (_, _, None) => unreachable!("every encode plan yields a file"),
        }
        Ok(())
    }

    pub(super) fn append_v3(
        &mut self,
        pending: &mut Pending,
        key: &str,
        mp4: &Path,
        start: f64,
        temporary: bool,
        duration: f64,
    ) -> Result<(), DriverError> {
        let size = fs::metadata(mp4).map(|m| m.len()).unwrap_or(0);
        let limit = VIDEO_FILE_MB * 1024 * 1024;
        let needs_new = match self.videos.get(key) {
            Some(f) => !f.inputs.is_empty() && f.bytes + size > limit && !f.inputs.iter().any(|p| p == mp4),
            None => true,
        };
        if needs_new {
            if self.videos.contains_key(key) {
                self.close_video(key)?;
            }
            let (chunk, file) = *self.video_counter.entry(key.to_string()).or_insert((0, 0));
            self.video_counter.insert(key.to_string(), next_file(chunk, file));
            self.videos.insert(key.to_string(), VideoFile { chunk, file, ..Default::default() });
        }
        let fps = self.fps as f64;
        let current = self.videos.get_mut(key).unwrap();
        // Several segments of one source episode share its appended MP4.
        let offset = match current.inputs.iter().position(|p| p == mp4) {
            Some(_) if current.inputs.last().is_some_and(|p| p == mp4) => {
                current.duration - last_input_duration(mp4, fps)?
            }
            _ => {
                let d = last_input_duration(mp4, fps)?;
                let offset = current.duration;
                current.inputs.push(mp4.to_path_buf());
                if temporary {
                    current.temporaries.push(mp4.to_path_buf());
                }
                current.duration += d;
                current.bytes += size;
                offset
            }
        };
        let from = offset + start;
        pending.meta.videos.insert(
            key.to_string(),
            meta::VideoSpan {
                chunk_index: current.chunk,
                file_index: current.file,
                from_timestamp: from,
                to_timestamp: from + duration,
            },
        );
        Ok(())
    }

    pub(super) fn close_video(&mut self, key: &str) -> Result<(), DriverError> {
        let Some(file) = self.videos.remove(key) else { return Ok(()) };
        if file.inputs.is_empty() {
            return Ok(());
        }
        let relative = fill_template(
            V3_VIDEO_PATH,
            &[
                ("video_key", TemplateValue::Text(key.into())),
                ("chunk_index", TemplateValue::Int(file.chunk)),
                ("file_index", TemplateValue::Int(file.file)),
            ],
        )
        .map_err(|e| DriverError::new(&self.root, e))?;
        let target = self.root.join(relative);
        if let Some(dir) = target.parent() {
            fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
        }
        if file.inputs.len() == 1 && file.temporaries.len() == 1 {
            fs::rename(&file.inputs[0], &target).map_err(|e| io_error(&target, "cannot move the encoded video", e))?;
        } else {
            let starts = scizor_video::concat_copy(&file.inputs, &target)
                .map_err(|e| DriverError::new(&target, e.to_string()))?;
            let expected = file.duration - last_input_duration(file.inputs.last().unwrap(), self.fps as f64)?;
            if starts.last().is_some_and(|s| (s - expected).abs() > 0.5 / self.fps as f64) {
                return Err(DriverError::new(
                    &target,
                    format!(
                        "concatenation placed the last input at {:.4} s, expected {expected:.4} s",
                        starts.last().unwrap()
                    ),
                ));
            }
            for t in &file.temporaries {
                let _ = fs::remove_file(t);
            }
        }
        self.note_video_info(key, &target)
    }

    pub(super) fn note_video_info(&mut self, key: &str, file: &Path) -> Result<(), DriverError> {
        if self.video_info.contains_key(key) {
            return Ok(());
        }
        let s = scizor_video::probe(file).map_err(|e| DriverError::new(file, e.to_string()).key(key.to_string()))?;
        let fps = if s.fps_den != 0 { s.fps_num as f64 / s.fps_den as f64 } else { self.fps as f64 };
        let fps_value = if fps.fract() == 0.0 { json!(fps as i64) } else { json!(fps) };
        self.video_info.insert(
            key.to_string(),
            json!({
                "video.height": s.height,
                "video.width": s.width,
                "video.codec": s.codec,
                "video.pix_fmt": s.pix_fmt,
                "video.is_depth_map": false,
                "video.fps": fps_value,
                "video.channels": 3,
                "has_audio": s.has_audio,
            }),
        );
        Ok(())
    }

    pub(super) fn v2_video_path(&self, episode_index: i64, key: &str) -> Result<PathBuf, DriverError> {
        fill_template(
            V2_VIDEO_PATH,
            &[
                ("episode_chunk", TemplateValue::Int(episode_index / CHUNKS_SIZE as i64)),
                ("video_key", TemplateValue::Text(key.into())),
                ("episode_index", TemplateValue::Int(episode_index)),
            ],
        )
        .map(|p| self.root.join(p))
        .map_err(|e| DriverError::new(&self.root, e))
    }
}

/// Duration of a per-episode MP4 by frame count, the rule concatenation offsets follow.
pub(super) fn last_input_duration(mp4: &Path, fps: f64) -> Result<f64, DriverError> {
    let s = scizor_video::probe(mp4).map_err(|e| DriverError::new(mp4, e.to_string()))?;
    Ok(s.frame_count as f64 / fps)
}

/// Places `from` at `to` (a new path): a hard link where the filesystem allows, else a copy.
/// Never onto an existing file: copying onto a hard link of the source would truncate the
/// source itself.
pub(super) fn link_or_copy(from: &Path, to: &Path) -> Result<(), DriverError> {
    if let Some(dir) = to.parent() {
        fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
    }
    match fs::hard_link(from, to) {
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            return Err(io_error(to, &format!("cannot place {} there", from.display()), "the file exists already"))
        }
        Err(_) => {}
    }
    let mut input = File::open(from).map_err(|e| io_error(from, "cannot open", e))?;
    let mut output = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(to)
        .map_err(|e| io_error(to, &format!("cannot copy {} there", from.display()), e))?;
    std::io::copy(&mut input, &mut output).map_err(|e| io_error(to, &format!("cannot copy {}", from.display()), e))?;
    output.sync_all().map_err(|e| io_error(to, "cannot write to disk", e))
}

/// What makes a file the same file whatever path reaches it: device and inode on Unix.
fn file_identity(path: &Path) -> Result<String, DriverError> {
    let meta = fs::metadata(path).map_err(|e| io_error(path, "cannot read", e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        Ok(format!("{}:{}", meta.dev(), meta.ino()))
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        fs::canonicalize(path).map(|p| p.display().to_string()).map_err(|e| io_error(path, "cannot resolve", e))
    }
}

/// lerobot's image stats of one camera over a segment of a LeRobot source episode (rows with
/// timestamps `ts_src`): its sampled frames decoded from the source video at lerobot's times.
pub(super) fn segment_visual_stats(
    src: &LeRobotSource,
    src_meta: &EpisodeMeta,
    key: &str,
    ts_src: &[f64],
) -> Result<FeatureStats, DriverError> {
    let file = src.video_file(src_meta, key)?;
    let from = match src.info.version {
        Version::V30 => src_meta.videos.get(key).map(|s| s.from_timestamp).unwrap_or(0.0),
        _ => 0.0,
    };
    let times: Vec<f64> = stats::image_sample_indices(ts_src.len()).into_iter().map(|i| from + ts_src[i]).collect();
    let frames = scizor_video::decode_at(&file, &times, 1e-4).map_err(|e| {
        DriverError::new(&file, e.to_string()).episode(src_meta.episode_index.to_string()).key(key.to_string())
    })?;
    let (height, width) = frames.first().map(|f| (f.height as usize, f.width as usize)).unwrap_or((0, 0));
    let refs: Vec<&[u8]> = frames.iter().map(|f| f.data.as_slice()).collect();
    Ok(stats::image_stats(&refs, height, width, 3))
}

/// Encodes or trims one camera of one episode; None when the plan needs no new file.
pub(super) fn run_video_plan(
    plan: &VideoPlan,
    out: &Path,
    fps: u32,
    settings: &EncoderSettings,
    wants_stats: bool,
) -> Result<Option<Encoded>, DriverError> {
    let fail = |e: scizor_video::VideoError| DriverError::new(out, e.to_string());
    match plan {
        VideoPlan::Reuse { .. } | VideoPlan::Append { .. } => Ok(None),
        VideoPlan::Trim { source_file, start_frame, end_frame } => {
            scizor_video::trim_reencode(source_file, *start_frame, *end_frame, fps, out, settings).map_err(fail)?;
            Ok(Some(Encoded { mp4: out.to_path_buf(), start: 0.0, temporary: true, stats: None }))
        }
        VideoPlan::Encode { frames } => {
            let (n, height, width) = match frames {
                FrameSource::Raw { data, height, width, channels } => {
                    (data.len() / (height * width * channels).max(1), *height, *width)
                }
                FrameSource::Encoded(f) => {
                    let first = image::load_from_memory(f.first().map(|v| v.as_slice()).unwrap_or(&[]))
                        .map_err(|e| DriverError::new(out, format!("frame 0: {e}")))?;
                    (f.len(), first.height() as usize, first.width() as usize)
                }
                FrameSource::Video { file, timestamps } => {
                    let s = scizor_video::probe(file).map_err(fail)?;
                    (timestamps.len(), s.height as usize, s.width as usize)
                }
            };
            let sample = if wants_stats { stats::image_sample_indices(n) } else { Vec::new() };
            let mut sampled: Vec<Vec<u8>> = Vec::new();
            let mut encoder = Encoder::create(out, width as u32, height as u32, fps, settings).map_err(fail)?;
            let mut push = |t: usize, rgb: &[u8], encoder: &mut Encoder| -> Result<(), DriverError> {
                if sample.binary_search(&t).is_ok() {
                    sampled.push(rgb.to_vec());
                }
                encoder.push_rgb(rgb).map_err(fail)
            };
            match frames {
                FrameSource::Raw { data, height, width, channels } => {
                    let step = height * width * channels;
                    for t in 0..n {
                        let frame = &data[t * step..(t + 1) * step];
                        if *channels == 3 {
                            push(t, frame, &mut encoder)?;
                        } else {
                            let rgb = to_rgb(frame, *channels);
                            push(t, &rgb, &mut encoder)?;
                        }
                    }
                }
                FrameSource::Encoded(list) => {
                    for (t, bytes) in list.iter().enumerate() {
                        let img = image::load_from_memory(bytes)
                            .map_err(|e| DriverError::new(out, format!("frame {t}: {e}")))?
                            .to_rgb8();
                        if img.width() as usize != width || img.height() as usize != height {
                            return Err(DriverError::new(
                                out,
                                format!("frame {t} is {}x{}, frame 0 {width}x{height}", img.width(), img.height()),
                            ));
                        }
                        push(t, img.as_raw(), &mut encoder)?;
                    }
                }
                FrameSource::Video { file, timestamps } => {
                    let decoded = scizor_video::decode_at(file, timestamps, 1e-4).map_err(fail)?;
                    for (t, f) in decoded.iter().enumerate() {
                        push(t, &f.data, &mut encoder)?;
                    }
                }
            }
            encoder.finish().map_err(fail)?;
            let stats = wants_stats.then(|| {
                let refs: Vec<&[u8]> = sampled.iter().map(|v| v.as_slice()).collect();
                stats::image_stats(&refs, height, width, 3)
            });
            Ok(Some(Encoded { mp4: out.to_path_buf(), start: 0.0, temporary: true, stats }))
        }
    }
}

pub(super) fn to_rgb(frame: &[u8], channels: usize) -> Vec<u8> {
    frame
        .chunks_exact(channels)
        .flat_map(|p| if channels == 1 { [p[0], p[0], p[0]] } else { [p[0], p[1], p[2]] })
        .collect()
}
