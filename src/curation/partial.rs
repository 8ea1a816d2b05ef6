//! The partial result of one shard of a sharded `score`, and the reduce step that turns every
//! shard's partial result into the one sidecar a single run would have written.
//!
//! Scoring is map then reduce. What depends on one episode only is mapped: the progress
//! model's bin probabilities per frame (from a model trained once, before), the subop scores
//! the reference variant derives from them, and each dedup chunk's joint feature (each
//! modality scaled to unit length per chunk). What depends on every episode is reduced: the
//! subop scores are recomputed from every episode's probabilities together (the OXE-compatible
//! variant runs across episode boundaries), and dedup clusters every chunk's feature with one
//! k-means and takes each chunk's largest similarity to an earlier member of its cluster, with
//! the same functions, on the same values, in the same order as a single run. The reduced
//! sidecar is therefore the single run's, bit for bit.
//!
//! A partial result is a Parquet table, one row per frame of the shard's episodes:
//! `episode`, `frame`, `subop_score`, `window_score`, `progress_probs` (list of float64),
//! `chunk_end` and `chunk_feature` (list of float32) on the first frame of each dedup chunk,
//! and the dataset's own `dedup_max_sim` / `dedup_chunk` where dedup was not computed. Its
//! key-value metadata `scizor.partial` says which shard of which dataset it is, and with which
//! settings it was made.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, Float32Array, Float64Array, Int64Array, ListArray, ListBuilder, PrimitiveBuilder, RecordBatch,
    StringArray,
};
use arrow::datatypes::{ArrowPrimitiveType, DataType, Field, Float32Type, Float64Type, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::{ArrowWriter, ProjectionMask};
use scizor_episode::{ChunkSimilarity, Source};

use super::dedup::streamed::FeatureRows;
use super::scores::{DatasetScores, EpisodeScoreSet};
use super::scoring::{reduce_dedup, subop_from_probs, ChunkFeatures, Features, MappedScores, ScoringSettings};
use crate::error::Error;
use crate::shard::ShardSpec;

/// The Parquet key-value metadata key of a partial result's header.
pub const PARTIAL_KEY: &str = "scizor.partial";

/// What a partial result says of itself.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PartialHeader {
    pub shard: ShardSpec,
    /// Episodes of the whole dataset, and the first and one-past-last the shard owns.
    pub dataset_episodes: usize,
    pub first_episode: usize,
    pub end_episode: usize,
    /// The scoring settings (every shard of one run has the same).
    pub settings: serde_json::Value,
    /// Where the mapped parts came from.
    pub origin: Vec<String>,
    /// Dedup chunk features: what they were computed from and the steps per chunk.
    pub chunk_from: Option<String>,
    pub chunk_steps: Option<usize>,
}

impl PartialHeader {
    /// The header of shard `shard` of a dataset of `episodes` episodes.
    pub fn new(shard: ShardSpec, episodes: usize, settings: serde_json::Value, mapped: &MappedScores) -> Self {
        let range = shard.range(episodes);
        PartialHeader {
            shard,
            dataset_episodes: episodes,
            first_episode: range.start,
            end_episode: range.end,
            settings,
            origin: mapped.origin.clone(),
            chunk_from: mapped.chunks.as_ref().map(|c| c.from.clone()),
            chunk_steps: mapped.chunks.as_ref().map(|c| c.steps),
        }
    }

    /// Whether prune could use the table as it is: no dataset-wide step is left to do.
    pub fn needs_reduce(&self) -> bool {
        self.chunk_steps.is_some()
    }
}

fn table_error(file: &Path, message: impl Into<String>) -> Error {
    Error::Table { file: file.display().to_string(), message: message.into() }
}

/// The header of a partial result; None for a table that is not one (a plain sidecar).
pub fn read_header(path: &Path) -> Result<Option<PartialHeader>, Error> {
    let file = File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| table_error(path, format!("not a Parquet file: {e}")))?;
    // The Arrow schema's metadata (stored in the file's ARROW:schema entry).
    let Some(value) = builder.schema().metadata().get(PARTIAL_KEY).cloned() else { return Ok(None) };
    serde_json::from_str(&value)
        .map(Some)
        .map_err(|e| table_error(path, format!("the {PARTIAL_KEY} metadata cannot be read: {e}")))
}

/// A list column of `T` values, null where there is no list.
fn list_of<T: ArrowPrimitiveType>(values: impl Iterator<Item = Option<Vec<T::Native>>>) -> ArrayRef {
    let mut b = ListBuilder::new(PrimitiveBuilder::<T>::new());
    for v in values {
        match v {
            Some(v) => {
                b.values().append_slice(&v);
                b.append(true);
            }
            None => b.append(false),
        }
    }
    Arc::new(b.finish())
}

fn schema(header: &PartialHeader) -> Result<Arc<Schema>, Error> {
    let list = |t: DataType| DataType::List(Arc::new(Field::new_list_field(t, true)));
    let fields = vec![
        Field::new("episode", DataType::Utf8, false),
        Field::new("frame", DataType::Int64, false),
        Field::new("subop_score", DataType::Float64, true),
        Field::new("window_score", DataType::Float64, true),
        Field::new("progress_probs", list(DataType::Float64), true),
        Field::new("dedup_max_sim", DataType::Float64, true),
        Field::new("dedup_chunk", DataType::Int64, true),
        Field::new("chunk_end", DataType::Int64, true),
        Field::new("chunk_feature", list(DataType::Float32), true),
    ];
    let header =
        serde_json::to_string(header).map_err(|e| Error::Table { file: String::new(), message: e.to_string() })?;
    Ok(Arc::new(Schema::new(fields).with_metadata(HashMap::from([(PARTIAL_KEY.to_string(), header)]))))
}

/// Writes the partial result of the shard `view` (its episodes, in order) from what was
/// mapped on it; one row group batch per episode, so memory stays with an episode.
pub fn write_partial(
    path: &Path,
    view: &dyn Source,
    mapped: &MappedScores,
    header: &PartialHeader,
) -> Result<(), Error> {
    let schema = schema(header)?;
    let out = File::create(path).map_err(|e| table_error(path, format!("cannot create: {e}")))?;
    let mut writer = ArrowWriter::try_new(out, schema.clone(), None).map_err(|e| table_error(path, e.to_string()))?;
    // Chunk features by episode, each (start, end, feature).
    let mut chunks: Vec<Vec<(usize, usize, &[f32])>> = vec![Vec::new(); view.episodes().len()];
    if let Some(c) = &mapped.chunks {
        let Features::Memory(features) = &c.features else {
            return Err(table_error(path, "a shard's chunk features are computed, not read"));
        };
        for ((ep, start, end), feature) in c.chunks.iter().zip(features) {
            chunks[*ep].push((*start, *end, feature));
        }
    }
    for (i, entry) in view.episodes().iter().enumerate() {
        let s = &mapped.scores.episodes[i];
        let len = entry.len;
        let mut stored_chunk = vec![None; len];
        for (c, ch) in s.dedup_chunks.iter().enumerate() {
            let end = ch.end.min(len);
            stored_chunk[ch.start.min(end)..end].fill(Some(c));
        }
        let mut chunk_end = vec![None; len];
        let mut chunk_feature: Vec<Option<Vec<f32>>> = vec![None; len];
        for (start, end, feature) in &chunks[i] {
            chunk_end[*start] = Some(*end as i64);
            chunk_feature[*start] = Some(feature.to_vec());
        }
        let probs = &mapped.probs[i];
        let columns: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(vec![entry.key.as_str(); len])),
            Arc::new(Int64Array::from_iter_values(0..len as i64)),
            Arc::new(Float64Array::from_iter(per_frame(&s.subop, len))),
            Arc::new(Float64Array::from_iter(per_frame(&s.window, len))),
            list_of::<Float64Type>((0..len).map(|f| probs.as_ref().map(|p| p[f].clone()))),
            Arc::new(Float64Array::from_iter(stored_chunk.iter().map(|c| c.map(|c| s.dedup_chunks[c].max_sim)))),
            Arc::new(Int64Array::from_iter(stored_chunk.iter().map(|c| c.map(|c| c as i64)))),
            Arc::new(Int64Array::from(chunk_end)),
            list_of::<Float32Type>(chunk_feature.into_iter()),
        ];
        let batch = RecordBatch::try_new(schema.clone(), columns).map_err(|e| table_error(path, e.to_string()))?;
        writer.write(&batch).map_err(|e| table_error(path, e.to_string()))?;
    }
    let file = writer.into_inner().map_err(|e| table_error(path, e.to_string()))?;
    file.sync_all().map_err(|e| table_error(path, format!("cannot write to disk: {e}")))?;
    Ok(())
}

fn per_frame(values: &Option<Vec<f64>>, len: usize) -> Vec<Option<f64>> {
    (0..len).map(|f| values.as_ref().map(|v| v[f])).collect()
}

/// Every shard's partial result read back onto the whole dataset: what the reduce step
/// starts from.
pub struct Gathered {
    pub mapped: MappedScores,
    pub headers: Vec<(PathBuf, PartialHeader)>,
}

/// The partial results `paths` (files, or folders of `*.parquet` files), read onto `source`
/// (the whole dataset). They must be partial results of one run: the same dataset and
/// settings, every episode in exactly one of them.
pub fn gather(paths: &[PathBuf], source: &dyn Source) -> Result<Gathered, Error> {
    // In the order of the episodes they hold, so their chunks come in dataset order.
    let mut found: Vec<(PartialHeader, PathBuf)> = Vec::new();
    for path in expand(paths)? {
        let header = read_header(&path)?.ok_or_else(|| {
            table_error(&path, "not a partial result of `score --shard` (no scizor.partial metadata)")
        })?;
        found.push((header, path));
    }
    found.sort_by_key(|(header, _)| header.first_episode);
    let files: Vec<PathBuf> = found.iter().map(|(_, p)| p.clone()).collect();
    let n = source.episodes().len();
    let index: HashMap<&str, usize> = source.episodes().iter().enumerate().map(|(i, e)| (e.key.as_str(), i)).collect();
    let mut mapped = MappedScores {
        scores: DatasetScores { origin: String::new(), episodes: vec![EpisodeScoreSet::default(); n] },
        probs: vec![None; n],
        ..Default::default()
    };
    let mut owner: Vec<Option<usize>> = vec![None; n];
    let mut headers: Vec<(PathBuf, PartialHeader)> = Vec::new();
    // (episode, start, end) of every chunk, in file order (which is dataset order, checked).
    let mut chunks: Vec<(usize, usize, usize)> = Vec::new();
    for (file_no, (header, path)) in found.into_iter().enumerate() {
        let path = &path;
        if header.dataset_episodes != n {
            return Err(table_error(
                path,
                format!(
                    "made from a dataset of {} episodes, but {} has {n}",
                    header.dataset_episodes,
                    source.info().path.display()
                ),
            ));
        }
        if let Some((first, h)) = headers.first() {
            if h.settings != header.settings
                || h.shard.count != header.shard.count
                || h.chunk_steps != header.chunk_steps
            {
                return Err(table_error(
                    path,
                    format!(
                        "made with other settings than {} ({}); the partial results of one run must agree",
                        first.display(),
                        first_difference(&h.settings, &header.settings)
                            .unwrap_or_else(|| format!("shards of {} and of {}", h.shard.count, header.shard.count))
                    ),
                ));
            }
        }
        read_rows(path, source, &index, file_no, &files, &mut owner, &mut mapped, &mut chunks)?;
        headers.push((path.clone(), header));
    }
    let Some((_, first)) = headers.first() else {
        return Err(Error::Table { file: String::new(), message: "no partial results given".into() });
    };
    if let Some(missing) = owner.iter().position(Option::is_none) {
        let shard = (0..first.shard.count)
            .map(|index| ShardSpec { index, count: first.shard.count })
            .find(|s| s.range(n).contains(&missing))
            .unwrap_or(ShardSpec::WHOLE);
        return Err(Error::Table {
            file: files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
            message: format!(
                "episode {} is in none of these partial results: shard {shard} is missing or failed",
                source.episodes()[missing].key
            ),
        });
    }
    if let Some(steps) = first.chunk_steps {
        if let Some(w) = chunks.windows(2).find(|w| (w[1].0, w[1].1) <= (w[0].0, w[0].1)) {
            let key = &source.episodes()[w[1].0].key;
            return Err(Error::Table {
                file: files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
                message: format!("episode {key}: the chunk at frame {} is out of order across the files", w[1].1),
            });
        }
        let rows = PartialRows { files: files.clone(), count: chunks.len() };
        mapped.chunks = Some(ChunkFeatures {
            from: first.chunk_from.clone().unwrap_or_default(),
            steps,
            chunks,
            features: Features::Partials(rows),
        });
    }
    mapped.origin = first.origin.clone();
    Ok(Gathered { mapped, headers })
}

/// The chunk features of the shards' partial results, read from the files in passes (the
/// reduce step never holds them all): row i is the i-th chunk of the files taken in order.
#[derive(Debug)]
pub struct PartialRows {
    files: Vec<PathBuf>,
    count: usize,
}

impl FeatureRows for PartialRows {
    fn len(&self) -> usize {
        self.count
    }

    fn scan(&self, wanted: &dyn Fn(usize) -> bool, f: &mut dyn FnMut(usize, &[f32])) -> Result<(), Error> {
        let mut i = 0;
        for path in &self.files {
            let file = File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")))?;
            let builder = ParquetRecordBatchReaderBuilder::try_new(file)
                .map_err(|e| table_error(path, format!("not a Parquet file: {e}")))?;
            let column = builder
                .schema()
                .index_of("chunk_feature")
                .map_err(|_| table_error(path, "missing column chunk_feature"))?;
            let mask = ProjectionMask::roots(builder.parquet_schema(), [column]);
            let reader =
                builder.with_projection(mask).build().map_err(|e| table_error(path, format!("cannot read: {e}")))?;
            for batch in reader {
                let batch = batch.map_err(|e| table_error(path, format!("cannot read a row group: {e}")))?;
                let lists = batch
                    .column(0)
                    .as_any()
                    .downcast_ref::<ListArray>()
                    .ok_or_else(|| table_error(path, "chunk_feature is not a list"))?;
                for row in 0..lists.len() {
                    if lists.is_null(row) {
                        continue;
                    }
                    if i >= self.count {
                        return Err(table_error(path, "more chunk features than when the files were first read"));
                    }
                    if wanted(i) {
                        let v = lists.value(row);
                        let v = v
                            .as_any()
                            .downcast_ref::<Float32Array>()
                            .ok_or_else(|| table_error(path, "chunk_feature is not a list of float32"))?;
                        f(i, v.values());
                    }
                    i += 1;
                }
            }
        }
        if i != self.count {
            return Err(Error::Table {
                file: self.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
                message: format!("{i} chunk features, {} when the files were first read", self.count),
            });
        }
        Ok(())
    }
}

/// The first key (dotted path) where two settings objects differ.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                match y.get(k) {
                    None => return Some(format!("{k} is only in one")),
                    Some(w) if v != w => {
                        return Some(match first_difference(v, w) {
                            Some(inner) => format!("{k}.{inner}"),
                            None => format!("{k}: {v} against {w}"),
                        })
                    }
                    _ => {}
                }
            }
            y.keys().find(|k| !x.contains_key(*k)).map(|k| format!("{k} is only in one"))
        }
        _ => None,
    }
}

/// Files of `paths`, a folder standing for its `*.parquet` files in name order.
pub fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| table_error(path, format!("cannot list: {e}")))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "parquet") && !hidden(p))
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(table_error(path, "the folder holds no .parquet files"));
            }
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    Ok(files)
}

/// Temporary outputs (`.NAME.scizor-tmp-PID`) and other dot files are not results.
fn hidden(path: &Path) -> bool {
    path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.'))
}

/// Per episode of one file: which frames had a row, and the dataset's own dedup (chunk number,
/// similarity) per frame.
type SeenFrames = (Vec<bool>, Vec<Option<(i64, f64)>>);

#[allow(clippy::too_many_arguments)] // the reader fills four accumulators of `gather` at once
fn read_rows(
    path: &Path,
    source: &dyn Source,
    index: &HashMap<&str, usize>,
    file_no: usize,
    files: &[PathBuf],
    owner: &mut [Option<usize>],
    mapped: &mut MappedScores,
    chunks: &mut Vec<(usize, usize, usize)>,
) -> Result<(), Error> {
    let file = File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| table_error(path, format!("cannot read: {e}")))?;
    // Per episode of this file: frames seen, stored dedup per frame.
    let mut seen: HashMap<usize, SeenFrames> = HashMap::new();
    for batch in reader {
        let batch = batch.map_err(|e| table_error(path, format!("cannot read a row group: {e}")))?;
        let col =
            |name: &str| batch.column_by_name(name).ok_or_else(|| table_error(path, format!("missing column {name}")));
        let episode = col("episode")?.as_any().downcast_ref::<StringArray>().cloned();
        let frame = col("frame")?.as_any().downcast_ref::<Int64Array>().cloned();
        let f64s = |name: &str| col(name).map(|c| c.as_any().downcast_ref::<Float64Array>().cloned());
        let (subop, window, stored_sim) = (f64s("subop_score")?, f64s("window_score")?, f64s("dedup_max_sim")?);
        let stored_chunk = col("dedup_chunk")?.as_any().downcast_ref::<Int64Array>().cloned();
        let chunk_end = col("chunk_end")?.as_any().downcast_ref::<Int64Array>().cloned();
        let probs = col("progress_probs")?.as_any().downcast_ref::<ListArray>().cloned();
        let feature = col("chunk_feature")?.as_any().downcast_ref::<ListArray>().cloned();
        let (Some(episode), Some(frame), Some(subop), Some(window), Some(stored_sim), Some(stored_chunk)) =
            (episode, frame, subop, window, stored_sim, stored_chunk)
        else {
            return Err(table_error(path, "a column has another type than a partial result's"));
        };
        let (Some(chunk_end), Some(probs), Some(feature)) = (chunk_end, probs, feature) else {
            return Err(table_error(path, "a column has another type than a partial result's"));
        };
        for row in 0..batch.num_rows() {
            let key = episode.value(row);
            let &ep = index.get(key).ok_or_else(|| {
                table_error(path, format!("episode {key} is not in {}", source.info().path.display()))
            })?;
            let len = source.episodes()[ep].len;
            match owner[ep] {
                Some(other) if other != file_no => {
                    return Err(table_error(
                        path,
                        format!(
                            "episode {key} is also in {}; partial results must not overlap",
                            files[other].display()
                        ),
                    ))
                }
                _ => owner[ep] = Some(file_no),
            }
            let f = frame.value(row);
            if f < 0 || f as usize >= len {
                return Err(table_error(path, format!("episode {key}: frame {f} is outside its {len} frames")));
            }
            let f = f as usize;
            let (frames, stored) = seen.entry(ep).or_insert_with(|| (vec![false; len], vec![None; len]));
            if std::mem::replace(&mut frames[f], true) {
                return Err(table_error(path, format!("episode {key}: frame {f} appears twice")));
            }
            let s = &mut mapped.scores.episodes[ep];
            if !subop.is_null(row) {
                s.subop.get_or_insert_with(|| vec![f64::NAN; len])[f] = subop.value(row);
            }
            if !window.is_null(row) {
                s.window.get_or_insert_with(|| vec![f64::NAN; len])[f] = window.value(row);
            }
            if !probs.is_null(row) {
                let p = probs.value(row);
                let p = p.as_any().downcast_ref::<Float64Array>().ok_or_else(|| table_error(path, "progress_probs"))?;
                mapped.probs[ep].get_or_insert_with(|| vec![Vec::new(); len])[f] = p.values().to_vec();
            }
            if !stored_chunk.is_null(row) && !stored_sim.is_null(row) {
                stored[f] = Some((stored_chunk.value(row), stored_sim.value(row)));
            }
            if !chunk_end.is_null(row) && !feature.is_null(row) {
                let end = chunk_end.value(row);
                if end <= f as i64 || end as usize > len {
                    return Err(table_error(path, format!("episode {key}: chunk at frame {f} ends at {end}")));
                }
                chunks.push((ep, f, end as usize));
            }
        }
    }
    for (ep, (frames, stored)) in seen {
        let key = &source.episodes()[ep].key;
        if let Some(missing) = frames.iter().position(|s| !s) {
            return Err(table_error(path, format!("episode {key}: no row for frame {missing}")));
        }
        let s = &mut mapped.scores.episodes[ep];
        if s.subop.as_ref().is_some_and(|v| v.iter().any(|x| x.is_nan())) {
            return Err(table_error(path, format!("episode {key}: subop_score is null at some frames")));
        }
        if mapped.probs[ep].as_ref().is_some_and(|p| p.iter().any(Vec::is_empty)) {
            return Err(table_error(path, format!("episode {key}: progress_probs is null at some frames")));
        }
        // The dataset's own dedup chunks, grouped by their number.
        let mut f = 0;
        while f < stored.len() {
            let Some((id, sim)) = stored[f] else {
                f += 1;
                continue;
            };
            let start = f;
            while f < stored.len() && stored[f].is_some_and(|(i, _)| i == id) {
                f += 1;
            }
            s.dedup_chunks.push(ChunkSimilarity { start, end: f, max_sim: sim });
        }
    }
    Ok(())
}

/// The reduce step: the gathered partial results of every shard, finished as a single run
/// finishes its own scores (subop from every episode's probabilities together, then the
/// dataset-wide dedup), with `settings`, which must be those the shards were scored with.
pub fn reduce(gathered: Gathered, source: &dyn Source, settings: &ScoringSettings) -> Result<DatasetScores, Error> {
    let said =
        serde_json::to_value(settings).map_err(|e| Error::Table { file: String::new(), message: e.to_string() })?;
    if let Some((path, header)) = gathered.headers.iter().find(|(_, h)| h.settings != said) {
        return Err(table_error(
            path,
            format!(
                "scored with other settings than this reduce step's ({}); give the reduce step the shards' options",
                first_difference(&header.settings, &said).unwrap_or_default()
            ),
        ));
    }
    let mut mapped = gathered.mapped;
    if mapped.probs.iter().any(Option::is_some) {
        let fps = source.info().fps.ok_or_else(|| table_error(&source.info().path, "the dataset has no fps"))?;
        subop_from_probs(&mapped.probs, fps, &settings.subopt, &mut mapped.scores)?;
    }
    if let Some(chunks) = mapped.chunks.take() {
        let said = reduce_dedup(source.episodes(), &mut mapped.scores, &chunks, settings)?;
        mapped.origin.push(said);
    }
    mapped.scores.origin = mapped.origin.join("; ");
    Ok(mapped.scores)
}
