//! Dataset metadata written at the end: info.json with its totals, the task table, the episode
//! table (Parquet for v3.0, JSON lines for v2.1) and stats.

use super::*;

impl LeRobotSink {
    pub(super) fn write_meta(&mut self) -> Result<(), DriverError> {
        let total_frames: usize = self.episodes.iter().map(|e| e.length).sum();
        let mut info = self.base_info.clone().unwrap_or_default();
        let mut features = Map::new();
        for f in &self.features {
            let mut entry = f.entry.clone();
            if let Some(v) = self.video_info.get(&f.name) {
                if let Some(o) = entry.as_object_mut() {
                    o.remove("video_info");
                    o.insert("info".into(), v.clone());
                }
            }
            features.insert(f.name.clone(), entry);
        }
        if self.options.record_provenance {
            features.insert(IS_SAMPLE.into(), json!({"dtype": "bool", "shape": [1], "names": null}));
        }
        let base_features = self.base_info.as_ref().and_then(|i| i.get("features")).and_then(Value::as_object).cloned();
        for name in DEFAULT_FEATURES {
            let entry = base_features.as_ref().and_then(|b| b.get(name).cloned()).unwrap_or_else(
                || json!({"dtype": if name == "timestamp" { "float32" } else { "int64" }, "shape": [1], "names": null}),
            );
            features.insert(name.to_string(), entry);
        }
        let has_video = self.features.iter().any(|f| matches!(f.storage, Storage::Video));
        info.insert("codebase_version".into(), json!(self.version.as_str()));
        if !info.contains_key("robot_type") {
            info.insert("robot_type".into(), Value::Null);
        }
        info.insert("total_episodes".into(), json!(self.episodes.len()));
        info.insert("total_frames".into(), json!(total_frames));
        info.insert("total_tasks".into(), json!(self.tasks.len()));
        match self.version {
            Version::V30 => {
                info.remove("total_videos");
                info.remove("total_chunks");
                info.insert("chunks_size".into(), json!(CHUNKS_SIZE));
                info.entry("data_files_size_in_mb").or_insert(json!(DATA_FILE_MB));
                info.entry("video_files_size_in_mb").or_insert(json!(VIDEO_FILE_MB));
                info.insert("data_path".into(), json!(V3_DATA_PATH));
                info.insert("video_path".into(), if has_video { json!(V3_VIDEO_PATH) } else { Value::Null });
            }
            _ => {
                let cameras = self.features.iter().filter(|f| matches!(f.storage, Storage::Video)).count();
                info.remove("data_files_size_in_mb");
                info.remove("video_files_size_in_mb");
                info.insert("total_videos".into(), json!(cameras * self.episodes.len()));
                info.insert("total_chunks".into(), json!(self.episodes.len().div_ceil(CHUNKS_SIZE).max(1)));
                info.insert("chunks_size".into(), json!(CHUNKS_SIZE));
                info.insert("data_path".into(), json!(V2_DATA_PATH));
                info.insert("video_path".into(), if has_video { json!(V2_VIDEO_PATH) } else { Value::Null });
            }
        }
        info.insert("fps".into(), json!(self.fps));
        let total = self.episodes.len();
        let splits = match self.options.validation {
            Some(_) => {
                let train = total - self.validation_episodes;
                json!({"train": format!("0:{train}"), "val": format!("{train}:{total}")})
            }
            None => json!({"train": format!("0:{total}")}),
        };
        info.insert("splits".into(), splits);
        info.insert("features".into(), Value::Object(features));
        // Reorder so the file reads like lerobot's: the known keys first, in its order.
        let order = [
            "codebase_version",
            "robot_type",
            "total_episodes",
            "total_frames",
            "total_tasks",
            "total_videos",
            "total_chunks",
            "chunks_size",
            "data_files_size_in_mb",
            "video_files_size_in_mb",
            "fps",
            "splits",
            "data_path",
            "video_path",
            "features",
        ];
        let mut ordered = Map::new();
        for k in order {
            if let Some(v) = info.remove(k) {
                ordered.insert(k.to_string(), v);
            }
        }
        ordered.extend(info);
        meta::write_json(&self.root.join(meta::INFO_FILE), &Value::Object(ordered))?;

        // Global stats: lerobot's aggregation over the episodes.
        let mut names: Vec<String> = Vec::new();
        for s in &self.episode_stats {
            for k in s.keys() {
                if !names.contains(k) {
                    names.push(k.clone());
                }
            }
        }
        let mut global = Map::new();
        for name in &names {
            let parts: Vec<FeatureStats> = self.episode_stats.iter().filter_map(|s| s.get(name).cloned()).collect();
            if !parts.is_empty() {
                global.insert(name.clone(), stats::aggregate(&parts).to_json());
            }
        }
        meta::write_json(&self.root.join(meta::STATS_JSON), &Value::Object(global))?;

        match self.version {
            Version::V30 => {
                self.write_tasks_parquet()?;
                self.write_episodes_parquet()?;
            }
            _ => self.write_jsonl_meta()?,
        }
        Ok(())
    }

    pub(super) fn write_tasks_parquet(&self) -> Result<(), DriverError> {
        let path = self.root.join(meta::TASKS_PARQUET);
        // pandas' form of `DataFrame({"task_index": ...}, index=tasks)`: the index stored as
        // `__index_level_0__` and named in the pandas metadata, which lerobot 0.4.x,
        // lerobot >= 0.5 and Rerun all read.
        let pandas = json!({
            "index_columns": ["__index_level_0__"],
            "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
                {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
            ],
            "creator": {"library": "scizor-convert", "version": env!("CARGO_PKG_VERSION")},
            "pandas_version": "2.2.3"
        });
        let schema = Arc::new(Schema::new_with_metadata(
            vec![
                Field::new("task_index", DataType::Int64, true),
                Field::new("__index_level_0__", DataType::Utf8, true),
            ],
            [("pandas".to_string(), pandas.to_string())]
                .into_iter()
                .collect::<std::collections::HashMap<String, String>>(),
        ));
        let batch = RecordBatch::try_new(
            schema.clone(),
            vec![
                Arc::new(Int64Array::from((0..self.tasks.len() as i64).collect::<Vec<_>>())),
                Arc::new(StringArray::from_iter_values(self.tasks.iter())),
            ],
        )
        .map_err(|e| DriverError::new(&path, e.to_string()))?;
        write_parquet(&path, &batch)
    }

    pub(super) fn write_episodes_parquet(&self) -> Result<(), DriverError> {
        let path = self.root.join(EPISODES_FILE);
        let rows = &self.episodes;
        let mut fields = Vec::new();
        let mut arrays: Vec<ArrayRef> = Vec::new();
        let mut push = |name: &str, array: ArrayRef| {
            fields.push(Field::new(name, array.data_type().clone(), true));
            arrays.push(array);
        };
        let ints = |f: &dyn Fn(&EpisodeMeta) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
        };
        push("episode_index", ints(&|e| e.episode_index));
        push("data/chunk_index", ints(&|e| e.data_chunk));
        push("data/file_index", ints(&|e| e.data_file));
        push("dataset_from_index", ints(&|e| e.from_index));
        push("dataset_to_index", ints(&|e| e.to_index));
        for f in self.features.iter().filter(|f| matches!(f.storage, Storage::Video)) {
            let k = &f.name;
            let span = |e: &EpisodeMeta| {
                e.videos.get(k).cloned().unwrap_or(meta::VideoSpan {
                    chunk_index: 0,
                    file_index: 0,
                    from_timestamp: 0.0,
                    to_timestamp: 0.0,
                })
            };
            push(&format!("videos/{k}/chunk_index"), ints(&|e| span(e).chunk_index));
            push(&format!("videos/{k}/file_index"), ints(&|e| span(e).file_index));
            push(
                &format!("videos/{k}/from_timestamp"),
                Arc::new(Float64Array::from(rows.iter().map(|e| span(e).from_timestamp).collect::<Vec<_>>())),
            );
            push(
                &format!("videos/{k}/to_timestamp"),
                Arc::new(Float64Array::from(rows.iter().map(|e| span(e).to_timestamp).collect::<Vec<_>>())),
            );
        }
        let tasks: Vec<Option<Vec<Option<String>>>> =
            rows.iter().map(|e| Some(e.tasks.iter().cloned().map(Some).collect())).collect();
        let mut tasks_builder = arrow::array::ListBuilder::new(arrow::array::StringBuilder::new());
        for t in tasks.into_iter().flatten() {
            for s in t {
                tasks_builder.values().append_option(s);
            }
            tasks_builder.append(true);
        }
        push("tasks", Arc::new(tasks_builder.finish()));
        push("length", ints(&|e| e.length as i64));
        // Stats columns, every feature that has stats, in lerobot's flattened form.
        let mut stat_features: Vec<String> = Vec::new();
        for e in rows {
            for k in e.stats.keys() {
                if !stat_features.contains(k) {
                    stat_features.push(k.clone());
                }
            }
        }
        for feature in &stat_features {
            let Some(template) = rows.iter().find_map(|e| e.stats.get(feature)) else { continue };
            for (stat, _, shape) in template.columns() {
                let values: Vec<Option<Vec<f64>>> = rows
                    .iter()
                    .map(|e| {
                        e.stats.get(feature).and_then(|s| s.columns().into_iter().find(|c| c.0 == stat).map(|c| c.1))
                    })
                    .collect();
                push(&format!("stats/{feature}/{stat}"), nested_list(&values, &shape, stat == "count"));
            }
        }
        push("meta/episodes/chunk_index", ints(&|_| 0));
        push("meta/episodes/file_index", ints(&|_| 0));
        if self.options.record_provenance || rows.iter().any(|e| e.extra.contains_key(SOURCE_EPISODE)) {
            push(
                SOURCE_EPISODE,
                Arc::new(StringArray::from_iter_values(
                    rows.iter()
                        .map(|e| e.extra.get(SOURCE_EPISODE).and_then(Value::as_str).unwrap_or_default().to_string()),
                )),
            );
            push(SOURCE_START, ints(&|e| e.extra.get(SOURCE_START).and_then(Value::as_i64).unwrap_or(0)));
            push(SOURCE_END, ints(&|e| e.extra.get(SOURCE_END).and_then(Value::as_i64).unwrap_or(0)));
        }
        let schema = Arc::new(Schema::new(fields));
        let batch = RecordBatch::try_new(schema, arrays).map_err(|e| DriverError::new(&path, e.to_string()))?;
        write_parquet(&path, &batch)
    }

    pub(super) fn write_jsonl_meta(&self) -> Result<(), DriverError> {
        let mut episodes = String::new();
        let mut stats_lines = String::new();
        for e in &self.episodes {
            let mut row = Map::new();
            row.insert("episode_index".into(), json!(e.episode_index));
            row.insert("tasks".into(), json!(e.tasks));
            row.insert("length".into(), json!(e.length));
            for (k, v) in &e.extra {
                row.insert(k.clone(), v.clone());
            }
            episodes.push_str(&Value::Object(row).to_string());
            episodes.push('\n');
            let stats: Map<String, Value> = e.stats.iter().map(|(k, s)| (k.clone(), s.to_json())).collect();
            stats_lines.push_str(&json!({"episode_index": e.episode_index, "stats": stats}).to_string());
            stats_lines.push('\n');
        }
        let tasks: String =
            self.tasks.iter().enumerate().map(|(i, t)| format!("{}\n", json!({"task_index": i, "task": t}))).collect();
        for (file, text) in
            [(meta::EPISODES_JSONL, episodes), (meta::EPISODES_STATS_JSONL, stats_lines), (meta::TASKS_JSONL, tasks)]
        {
            let path = self.root.join(file);
            fs::write(&path, text).map_err(|e| io_error(&path, "cannot write", e))?;
        }
        Ok(())
    }
}

/// A column of per-row nested lists of f64 (or i64 for `count`) following `shape`.
pub(super) fn nested_list(values: &[Option<Vec<f64>>], shape: &[usize], integer: bool) -> ArrayRef {
    let flat: Vec<f64> = values.iter().flat_map(|v| v.clone().unwrap_or_default()).collect();
    let mut array: ArrayRef = if integer {
        Arc::new(Int64Array::from(flat.iter().map(|&v| v as i64).collect::<Vec<_>>()))
    } else {
        Arc::new(Float64Array::from(flat))
    };
    let dims: Vec<usize> = if shape.is_empty() { vec![1] } else { shape.to_vec() };
    // Inner axes first; each level groups the one below into lists of its length.
    let mut count: usize = values.iter().map(|v| v.as_ref().map_or(0, |v| v.len())).sum();
    for (level, &dim) in dims.iter().enumerate().rev() {
        let groups = if level == 0 { values.len() } else { count / dim.max(1) };
        let lengths: Vec<usize> = if level == 0 {
            values
                .iter()
                .map(|v| v.as_ref().map_or(0, |v| v.len() / dims[1..].iter().product::<usize>().max(1)))
                .collect()
        } else {
            vec![dim; groups]
        };
        let field = Arc::new(Field::new("element", array.data_type().clone(), true));
        array = Arc::new(ListArray::new(field, OffsetBuffer::from_lengths(lengths), array, None));
        count = groups;
    }
    array
}
