//! One output episode's rows: the native rows sliced as stored, or a foreign episode's columns
//! built from the neutral model (the write plan's features), with their stats; written to the
//! data Parquet files.

use super::*;

impl LeRobotSink {
    /// Reads a segment, builds its rows and plans its videos; nothing is encoded yet.
    pub(super) fn prepare(&mut self, source: &dyn Source, segment: &Segment) -> Result<Pending, DriverError> {
        let episode_index = (self.episodes.len() + self.queue.len()) as i64;
        let (a, b) = (segment.start, segment.end);
        let n = b - a;
        if n == 0 {
            return Err(DriverError::new(&self.root, "an empty segment cannot be a LeRobot episode")
                .episode(segment.source_key.clone()));
        }
        let from_index = self.next_index;
        self.next_index += n as i64;
        let provenance = self.options.record_provenance.then(|| (segment.source_key.clone(), a, b));
        // What a whole episode of a pruned LeRobot dataset says of its own source (a merge of
        // shard outputs), carried into the episode table as it was.
        let mut carried = None;
        let mut meta = EpisodeMeta {
            episode_index,
            tasks: Vec::new(),
            length: n,
            data_chunk: 0,
            data_file: 0,
            from_index,
            to_index: from_index + n as i64,
            videos: BTreeMap::new(),
            stats: BTreeMap::new(),
            extra: Map::new(),
        };
        let mut columns: Vec<(Field, ArrayRef)> = Vec::new();
        let mut videos = Vec::new();
        let mut stats_map = BTreeMap::new();
        let mut visual_stats_needed = Vec::new();
        let timestamps: Vec<f64>;
        let task_indices: Vec<i64>;
        if let Some(src) = source.as_any().downcast_ref::<LeRobotSource>() {
            let rows = src.episode_rows(segment.source_index)?.slice(a, n);
            let src_meta = src.episode_meta(segment.source_index).clone();
            if segment.is_whole_episode() {
                let extra = &src_meta.extra;
                if let (Some(key), Some(start), Some(end)) = (
                    extra.get(SOURCE_EPISODE).and_then(Value::as_str),
                    extra.get(SOURCE_START).and_then(Value::as_u64),
                    extra.get(SOURCE_END).and_then(Value::as_u64),
                ) {
                    carried = Some((key.to_string(), start as usize, end as usize));
                }
            }
            let ts_src: Vec<f64> =
                match column_from_arrow(rows.column_by_name("timestamp").map(|c| c.as_ref()).ok_or_else(|| {
                    DriverError::new(src.root(), "no timestamp column").episode(segment.source_key.clone())
                })?) {
                    Ok(Column::Numeric(c)) => c.to_f64(),
                    _ => {
                        return Err(DriverError::new(src.root(), "timestamp is not numeric")
                            .episode(segment.source_key.clone()))
                    }
                };
            // Every output episode starts at time 0: its video is either the source MP4 (v3.0
            // spans, v2.1 segments that start at source frame 0) or an exact re-encode.
            timestamps = ts_src.iter().map(|t| t - ts_src[0]).collect();
            let src_tasks: Vec<i64> = match rows.column_by_name("task_index").map(|c| column_from_arrow(c.as_ref())) {
                Some(Ok(Column::Numeric(c))) => c.to_f64().into_iter().map(|v| v as i64).collect(),
                _ => vec![0; n],
            };
            let mut remapped = Vec::with_capacity(n);
            for t in src_tasks {
                let text = src.tasks.get(&t).cloned().ok_or_else(|| {
                    DriverError::new(src.root(), format!("task_index {t} is not in the task table"))
                        .episode(segment.source_key.clone())
                })?;
                remapped.push(self.task_index(&text));
            }
            task_indices = remapped;
            let whole = segment.is_whole_episode();
            for feature in self.features.clone() {
                match &feature.storage {
                    Storage::Video => {
                        let plan = self.plan_native_video(src, &src_meta, &feature.source_key, &ts_src, a, b)?;
                        videos.push((feature.name.clone(), plan));
                        if !whole {
                            // A cut segment's visual stats are its own: lerobot's frame sample of
                            // the segment, decoded from the source video.
                            let feature_stats = segment_visual_stats(src, &src_meta, &feature.source_key, &ts_src)?;
                            stats_map.insert(feature.name.clone(), feature_stats);
                        } else if let Some(s) = src_meta.stats.get(&feature.source_key) {
                            stats_map.insert(feature.name.clone(), s.clone());
                        }
                    }
                    _ => {
                        let Some(col) = rows.column_by_name(&feature.source_key) else {
                            return Err(DriverError::new(src.root(), "column missing from the data file")
                                .episode(segment.source_key.clone())
                                .key(feature.source_key.clone()));
                        };
                        let field = rows.schema().field_with_name(&feature.source_key).unwrap().clone();
                        columns.push((field.with_name(&feature.name), col.clone()));
                        if whole {
                            if let Some(s) = src_meta.stats.get(&feature.source_key) {
                                stats_map.insert(feature.name.clone(), s.clone());
                                continue;
                            }
                        }
                        if let Ok(Column::Numeric(c)) = column_from_arrow(col.as_ref()) {
                            stats_map.insert(feature.name.clone(), stats::column_stats(&c));
                        } else if matches!(feature.storage, Storage::Image) {
                            if let Some(s) = src_meta.stats.get(&feature.source_key) {
                                stats_map.insert(feature.name.clone(), s.clone());
                            }
                        }
                    }
                }
            }
            if whole {
                self.report.episodes_copied_whole += 1;
            }
        } else {
            let episode = source.read_episode(segment.source_index)?;
            if episode.len < b {
                return Err(DriverError::new(
                    &source.info().path,
                    format!("segment ends at {b} but the episode has {} steps", episode.len),
                )
                .episode(segment.source_key.clone()));
            }
            timestamps = (0..n).map(|t| t as f64 / self.fps as f64).collect();
            let task = self.plan.language(&episode, a, b).map(|l| l.text).unwrap_or_default();
            let t = self.task_index(&task);
            task_indices = vec![t; n];
            for feature in self.features.clone() {
                let Some(column) = episode.steps.get(&feature.source_key) else {
                    return Err(DriverError::new(&source.info().path, "feature missing from this episode")
                        .episode(segment.source_key.clone())
                        .key(feature.source_key.clone()));
                };
                let fail = |m: String| {
                    DriverError::new(&source.info().path, m)
                        .episode(segment.source_key.clone())
                        .key(feature.source_key.clone())
                };
                match (&feature.storage, column) {
                    (Storage::Numeric(dtype, shape), Column::Numeric(c)) => {
                        let mut part = c.slice(a, b);
                        if part.dtype != *dtype || &part.step_shape != shape {
                            return Err(fail(format!(
                                "{} {:?} here, {} {:?} in the first episode",
                                part.dtype.numpy_name(),
                                part.step_shape,
                                dtype.numpy_name(),
                                shape
                            )));
                        }
                        stats_map.insert(feature.name.clone(), stats::column_stats(&part));
                        // LeRobot's shape [1] is a scalar column (HF `Value`), not a list of one.
                        if part.step_shape == [1] {
                            part.step_shape.clear();
                        }
                        let array = numeric_to_arrow(&part);
                        columns.push((Field::new(&feature.name, array.data_type().clone(), true), array));
                    }
                    (Storage::Text, Column::Text(t)) => {
                        let array = text_to_arrow(&t[a..b]);
                        columns.push((Field::new(&feature.name, DataType::Utf8, true), array));
                    }
                    (Storage::Image, Column::EncodedImages { frames, .. }) => {
                        let array = images_to_arrow(&frames[a..b]);
                        columns.push((Field::new(&feature.name, array.data_type().clone(), true), array));
                        stats_map.insert(feature.name.clone(), encoded_image_stats(&frames[a..b]).map_err(fail)?);
                    }
                    (Storage::Image, Column::Numeric(c)) => {
                        let (h, w, ch) = hwc(c).ok_or_else(|| fail("not an H x W x C uint8 image".into()))?;
                        let frames = (a..b)
                            .map(|t| encode_png(c.step(t).unwrap(), w, h, ch))
                            .collect::<Result<Vec<_>, _>>()
                            .map_err(fail)?;
                        let array = images_to_arrow(&frames);
                        columns.push((Field::new(&feature.name, array.data_type().clone(), true), array));
                        let sampled: Vec<&[u8]> =
                            stats::image_sample_indices(n).into_iter().map(|i| c.step(a + i).unwrap()).collect();
                        stats_map.insert(feature.name.clone(), stats::image_stats(&sampled, h, w, ch));
                    }
                    (Storage::Video, Column::Numeric(c)) => {
                        let (h, w, ch) = hwc(c).ok_or_else(|| fail("not an H x W x C uint8 image".into()))?;
                        let data = c.slice(a, b).data;
                        videos.push((
                            feature.name.clone(),
                            VideoPlan::Encode { frames: FrameSource::Raw { data, height: h, width: w, channels: ch } },
                        ));
                        visual_stats_needed.push(feature.name.clone());
                    }
                    (Storage::Video, Column::EncodedImages { frames, .. }) => {
                        videos.push((
                            feature.name.clone(),
                            VideoPlan::Encode { frames: FrameSource::Encoded(frames[a..b].to_vec()) },
                        ));
                        visual_stats_needed.push(feature.name.clone());
                    }
                    (Storage::Video, Column::VideoFrames { file, timestamps }) => {
                        let frames = FrameSource::Video { file: file.clone(), timestamps: timestamps[a..b].to_vec() };
                        videos.push((feature.name.clone(), VideoPlan::Encode { frames }));
                        visual_stats_needed.push(feature.name.clone());
                    }
                    (_, other) => {
                        return Err(fail(format!("a {} column cannot be written as declared", column_kind(other))))
                    }
                }
            }
        }
        // Provenance, a feature of the output like the source's own (where a native copy of a
        // pruned dataset puts it: shards merged are then the single prune's columns), then the
        // five default columns.
        if provenance.is_some() {
            let mask: Vec<bool> = segment.roles.iter().map(|r| *r == FrameRole::Sample).collect();
            let values: Vec<f64> = mask.iter().map(|&m| m as u8 as f64).collect();
            stats_map.insert(IS_SAMPLE.to_string(), stats::numeric_stats(&values, &[1]));
            columns.push((Field::new(IS_SAMPLE, DataType::Boolean, true), Arc::new(BooleanArray::from(mask))));
        }
        let ts32: Vec<f32> = timestamps.iter().map(|&t| t as f32).collect();
        let frame_index: Vec<i64> = (0..n as i64).collect();
        let index: Vec<i64> = (from_index..from_index + n as i64).collect();
        let defaults: [(&str, ArrayRef); 5] = [
            ("timestamp", Arc::new(Float32Array::from(ts32.clone()))),
            ("frame_index", Arc::new(Int64Array::from(frame_index.clone()))),
            ("episode_index", Arc::new(Int64Array::from(vec![episode_index; n]))),
            ("index", Arc::new(Int64Array::from(index.clone()))),
            ("task_index", Arc::new(Int64Array::from(task_indices.clone()))),
        ];
        for (name, array) in defaults {
            let values: Vec<f64> = match name {
                "timestamp" => ts32.iter().map(|&v| v as f64).collect(),
                "frame_index" => frame_index.iter().map(|&v| v as f64).collect(),
                "episode_index" => vec![episode_index as f64; n],
                "index" => index.iter().map(|&v| v as f64).collect(),
                _ => task_indices.iter().map(|&v| v as f64).collect(),
            };
            let feature_stats = if name == "timestamp" {
                stats::numeric_stats_f32(&ts32, &[1])
            } else {
                stats::numeric_stats(&values, &[1])
            };
            stats_map.insert(name.to_string(), feature_stats);
            columns.push((Field::new(name, array.data_type().clone(), true), array));
        }
        let mut tasks_here: Vec<String> = Vec::new();
        for t in &task_indices {
            let text = &self.tasks[*t as usize];
            if !tasks_here.contains(text) {
                tasks_here.push(text.clone());
            }
        }
        meta.tasks = tasks_here;
        let schema = match &self.schema {
            Some(s) => s.clone(),
            None => {
                let mut metadata: std::collections::HashMap<String, String> = std::collections::HashMap::new();
                let native = source.as_any().downcast_ref::<LeRobotSource>();
                if let Some(src) = native.filter(|_| self.options.feature_edits.is_empty()) {
                    // The source's schema metadata (huggingface or pandas) describes the same
                    // columns with the same types, so it stays (after feature edits it would
                    // not: ours describes the columns written).
                    if let Ok(rows) = src.episode_rows(segment.source_index) {
                        metadata = rows.schema().metadata().iter().map(|(k, v)| (k.clone(), v.clone())).collect();
                    }
                }
                if !metadata.contains_key("huggingface") && !metadata.contains_key("pandas") {
                    metadata.insert("huggingface".to_string(), hf_metadata(&columns, &self.features).to_string());
                }
                let schema = Arc::new(Schema::new_with_metadata(
                    columns.iter().map(|(f, _)| f.clone()).collect::<Vec<_>>(),
                    metadata,
                ));
                self.schema = Some(schema.clone());
                schema
            }
        };
        let batch = RecordBatch::try_new(schema, columns.into_iter().map(|(_, a)| a).collect()).map_err(|e| {
            DriverError::new(&self.root, format!("episode columns differ from the first episode's: {e}"))
                .episode(segment.source_key.clone())
        })?;
        let provenance = provenance.or(carried);
        Ok(Pending { meta, batch, videos, stats: stats_map, visual_stats_needed, provenance, frames: n })
    }

    pub(super) fn write_rows(&mut self, mut pending: Pending) -> Result<(), DriverError> {
        let props =
            || WriterProperties::builder().set_compression(Compression::SNAPPY).set_dictionary_enabled(true).build();
        let schema = pending.batch.schema();
        let (path, chunk, file) = match self.version {
            Version::V30 => {
                let limit = DATA_FILE_MB * 1024 * 1024;
                if self
                    .data
                    .as_ref()
                    .is_some_and(|d| d.writer.bytes_written() as u64 + d.writer.in_progress_size() as u64 > limit)
                {
                    self.close_data()?;
                }
                if self.data.is_none() {
                    let (chunk, file) = self.data_counter;
                    self.data_counter = next_file(chunk, file);
                    let relative = fill_template(
                        V3_DATA_PATH,
                        &[("chunk_index", TemplateValue::Int(chunk)), ("file_index", TemplateValue::Int(file))],
                    )
                    .map_err(|e| DriverError::new(&self.root, e))?;
                    let path = self.root.join(relative);
                    let writer = new_writer(&path, schema.clone(), props())?;
                    self.data = Some(DataFile { writer, path, chunk, file });
                }
                let d = self.data.as_ref().unwrap();
                (d.path.clone(), d.chunk, d.file)
            }
            _ => {
                let i = pending.meta.episode_index;
                let relative = fill_template(
                    V2_DATA_PATH,
                    &[
                        ("episode_chunk", TemplateValue::Int(i / CHUNKS_SIZE as i64)),
                        ("episode_index", TemplateValue::Int(i)),
                    ],
                )
                .map_err(|e| DriverError::new(&self.root, e))?;
                let path = self.root.join(relative);
                self.data = Some(DataFile {
                    writer: new_writer(&path, schema.clone(), props())?,
                    path: path.clone(),
                    chunk: i / CHUNKS_SIZE as i64,
                    file: i,
                });
                (path, i / CHUNKS_SIZE as i64, i)
            }
        };
        let d = self.data.as_mut().unwrap();
        d.writer.write(&pending.batch).map_err(|e| io_error(&path, "cannot write rows", e))?;
        // One row group per episode, as lerobot writes, so a reader can skip to an episode.
        d.writer.flush().map_err(|e| io_error(&path, "cannot write rows", e))?;
        if self.version != Version::V30 {
            self.close_data()?;
        }
        pending.meta.data_chunk = chunk;
        pending.meta.data_file = file;
        if let Some((key, start, end)) = &pending.provenance {
            pending.meta.extra.insert(SOURCE_EPISODE.into(), json!(key));
            pending.meta.extra.insert(SOURCE_START.into(), json!(*start as i64));
            pending.meta.extra.insert(SOURCE_END.into(), json!(*end as i64));
        }
        pending.meta.stats = pending.stats.clone();
        self.report.episodes += 1;
        self.report.steps += pending.frames;
        self.episode_stats.push(pending.stats);
        self.episodes.push(pending.meta);
        Ok(())
    }

    pub(super) fn close_data(&mut self) -> Result<(), DriverError> {
        if let Some(d) = self.data.take() {
            d.writer.close().map_err(|e| io_error(&d.path, "cannot finish the Parquet file", e))?;
        }
        Ok(())
    }
}

pub(super) fn hwc(c: &NumericColumn) -> Option<(usize, usize, usize)> {
    match (c.dtype, c.step_shape.as_slice()) {
        (DType::U8, [h, w, ch]) if [1, 3, 4].contains(ch) => Some((*h, *w, *ch)),
        _ => None,
    }
}

pub(super) fn encode_png(pixels: &[u8], width: usize, height: usize, channels: usize) -> Result<Vec<u8>, String> {
    let color = match channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        c => return Err(format!("{c} channels")),
    };
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(pixels, width as u32, height as u32, color)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

pub(super) fn encoded_image_stats(frames: &[Vec<u8>]) -> Result<FeatureStats, String> {
    let picks = stats::image_sample_indices(frames.len());
    let mut decoded = Vec::new();
    let (mut h, mut w) = (0, 0);
    for i in picks {
        let img = image::load_from_memory(&frames[i]).map_err(|e| format!("frame {i}: {e}"))?.to_rgb8();
        h = img.height() as usize;
        w = img.width() as usize;
        decoded.push(img.into_raw());
    }
    let refs: Vec<&[u8]> = decoded.iter().map(|v| v.as_slice()).collect();
    Ok(stats::image_stats(&refs, h, w, 3))
}

pub(super) fn column_kind(c: &Column) -> &'static str {
    match c {
        Column::Numeric(_) => "numeric",
        Column::EncodedImages { .. } => "encoded image",
        Column::VideoFrames { .. } => "video",
        Column::Text(_) => "text",
    }
}
