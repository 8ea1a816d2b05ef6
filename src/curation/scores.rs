//! Scores for every transition of a dataset: read from the dataset itself (the SCIZOR
//! reference layouts) or from a sidecar Parquet table, and written back as a sidecar.
//!
//! Sidecar contract: columns `episode` (utf8 key), `frame` (int64, index in the source
//! episode) and any of `subop_score` (float64, before the α mix), `dedup_max_sim` (float64,
//! the frame's chunk similarity), `keep` (bool), plus optional `dedup_chunk` (int64 chunk
//! number inside the episode; without it chunks are the 2 s windows of the timeline).

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use scizor_episode::ChunkSimilarity;
use scizor_episode::Source;

use crate::error::Error;
use crate::normalize::timeline;

/// Scores of one episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeScoreSet {
    /// Per-transition suboptimality before the α mix.
    pub subop: Option<Vec<f64>>,
    /// Dedup chunks with their similarity, ascending by start.
    pub dedup_chunks: Vec<ChunkSimilarity>,
    /// An imported removal decision: false removes the frame.
    pub keep: Option<Vec<bool>>,
    /// Per frame, the window score the subop score was aggregated from (computed scores).
    pub window: Option<Vec<f64>>,
    /// Per dedup chunk, the id (`{episode}-{start}-{end}`) of the earlier chunk it is most
    /// similar to (computed scores).
    pub dedup_most_similar: Vec<Option<String>>,
}

impl EpisodeScoreSet {
    /// Whether the episode has any score or decision at all.
    pub fn is_scored(&self) -> bool {
        self.subop.is_some() || !self.dedup_chunks.is_empty() || self.keep.is_some()
    }
}

/// Scores for every episode of a Source, indexed like `Source::episodes()`.
#[derive(Clone, Debug, Default)]
pub struct DatasetScores {
    /// Where the scores came from, for the summary.
    pub origin: String,
    pub episodes: Vec<EpisodeScoreSet>,
}

impl DatasetScores {
    pub fn has_any(&self) -> bool {
        self.episodes.iter().any(EpisodeScoreSet::is_scored)
    }

    /// No scores for any episode of `source`: a decision from rules alone.
    pub fn none(source: &dyn Source, origin: &str) -> Self {
        DatasetScores { origin: origin.into(), episodes: vec![EpisodeScoreSet::default(); source.episodes().len()] }
    }

    pub fn scored_episodes(&self) -> usize {
        self.episodes.iter().filter(|e| e.is_scored()).count()
    }
}

fn table_error(file: &Path, message: impl Into<String>) -> Error {
    Error::Table { file: file.display().to_string(), message: message.into() }
}

/// Scores stored inside the dataset in the SCIZOR reference layout.
pub fn from_source(source: &dyn Source) -> Result<DatasetScores, Error> {
    let mut episodes = Vec::with_capacity(source.episodes().len());
    for index in 0..source.episodes().len() {
        let native = source.native_scores(index)?;
        episodes.push(match native {
            Some(s) => EpisodeScoreSet {
                subop: s.subop,
                dedup_chunks: s.dedup_chunks.unwrap_or_default(),
                ..Default::default()
            },
            None => EpisodeScoreSet::default(),
        });
    }
    Ok(DatasetScores { origin: format!("{} (in-file SCIZOR scores)", source.info().path.display()), episodes })
}

fn column(batch: &RecordBatch, name: &str, file: &Path, want: &DataType) -> Result<Option<ArrayRef>, Error> {
    let Some(col) = batch.column_by_name(name) else { return Ok(None) };
    arrow::compute::cast(col, want)
        .map(Some)
        .map_err(|e| table_error(file, format!("column {name} cannot be read as {want}: {e}")))
}

/// Frame values of one episode collected from the table, before checking completeness.
#[derive(Default)]
struct Collected {
    subop: Vec<Option<f64>>,
    dedup: Vec<Option<f64>>,
    chunk: Vec<Option<i64>>,
    keep: Vec<Option<bool>>,
    seen: Vec<bool>,
}

/// Reads a sidecar score table for `source`. Every row must name an episode of the source
/// and a frame inside it; an episode with rows must have a row for every frame.
pub fn from_sidecar(path: &Path, source: &dyn Source) -> Result<DatasetScores, Error> {
    let file = File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| table_error(path, format!("not a Parquet file: {e}")))?
        .build()
        .map_err(|e| table_error(path, format!("cannot read: {e}")))?;
    let index: HashMap<&str, usize> = source.episodes().iter().enumerate().map(|(i, e)| (e.key.as_str(), i)).collect();
    let mut collected: Vec<Option<Collected>> = (0..source.episodes().len()).map(|_| None).collect();
    let (mut has_subop, mut has_dedup, mut has_keep, mut has_chunk) = (false, false, false, false);
    for batch in reader {
        let batch = batch.map_err(|e| table_error(path, format!("cannot read a row group: {e}")))?;
        let episode = column(&batch, "episode", path, &DataType::Utf8)?
            .ok_or_else(|| table_error(path, "missing column episode"))?;
        let frame = column(&batch, "frame", path, &DataType::Int64)?
            .ok_or_else(|| table_error(path, "missing column frame"))?;
        let subop = column(&batch, "subop_score", path, &DataType::Float64)?;
        let dedup = column(&batch, "dedup_max_sim", path, &DataType::Float64)?;
        let chunk = column(&batch, "dedup_chunk", path, &DataType::Int64)?;
        let keep = column(&batch, "keep", path, &DataType::Boolean)?;
        has_subop |= subop.is_some();
        // An all-null column (a shard's table where dedup was not computed) is no column.
        has_dedup |= dedup.as_ref().is_some_and(|a| a.null_count() < a.len());
        has_keep |= keep.is_some();
        has_chunk |= chunk.is_some();
        let episode = episode.as_any().downcast_ref::<StringArray>().expect("cast to utf8");
        let frame = frame.as_any().downcast_ref::<Int64Array>().expect("cast to int64");
        let f64_col =
            |a: &Option<ArrayRef>| a.as_ref().map(|a| a.as_any().downcast_ref::<Float64Array>().expect("cast").clone());
        let (subop, dedup) = (f64_col(&subop), f64_col(&dedup));
        let chunk = chunk.as_ref().map(|a| a.as_any().downcast_ref::<Int64Array>().expect("cast").clone());
        let keep = keep.as_ref().map(|a| a.as_any().downcast_ref::<BooleanArray>().expect("cast").clone());
        for row in 0..batch.num_rows() {
            if episode.is_null(row) || frame.is_null(row) {
                return Err(table_error(path, format!("row {row}: episode and frame must not be null")));
            }
            let key = episode.value(row);
            let &ep = index.get(key).ok_or_else(|| {
                table_error(path, format!("episode {key} is not in {}", source.info().path.display()))
            })?;
            let len = source.episodes()[ep].len;
            let f = frame.value(row);
            if f < 0 || f as usize >= len {
                return Err(table_error(path, format!("episode {key}: frame {f} is outside its {len} frames")));
            }
            let c = collected[ep].get_or_insert_with(|| Collected {
                subop: vec![None; len],
                dedup: vec![None; len],
                chunk: vec![None; len],
                keep: vec![None; len],
                seen: vec![false; len],
            });
            let f = f as usize;
            if c.seen[f] {
                return Err(table_error(path, format!("episode {key}: frame {f} appears twice")));
            }
            c.seen[f] = true;
            let get = |a: &Option<Float64Array>| a.as_ref().filter(|a| !a.is_null(row)).map(|a| a.value(row));
            c.subop[f] = get(&subop);
            c.dedup[f] = get(&dedup);
            c.chunk[f] = chunk.as_ref().filter(|a| !a.is_null(row)).map(|a| a.value(row));
            c.keep[f] = keep.as_ref().filter(|a| !a.is_null(row)).map(|a| a.value(row));
        }
    }
    let fps = source.info().fps;
    let mut episodes = Vec::with_capacity(collected.len());
    for (ep, c) in collected.into_iter().enumerate() {
        let key = &source.episodes()[ep].key;
        let Some(c) = c else {
            episodes.push(EpisodeScoreSet::default());
            continue;
        };
        if let Some(missing) = c.seen.iter().position(|s| !s) {
            return Err(table_error(
                path,
                format!("episode {key}: no row for frame {missing}; a scored episode needs every frame"),
            ));
        }
        let complete = |values: &[Option<f64>], name: &str| -> Result<Option<Vec<f64>>, Error> {
            if values.iter().all(Option::is_none) {
                return Ok(None);
            }
            values
                .iter()
                .enumerate()
                .map(|(f, v)| v.ok_or_else(|| table_error(path, format!("episode {key}: {name} is null at frame {f}"))))
                .collect::<Result<Vec<_>, _>>()
                .map(Some)
        };
        let subop = if has_subop { complete(&c.subop, "subop_score")? } else { None };
        let dedup_frames = if has_dedup {
            complete(&c.dedup.iter().map(|v| v.or(Some(f64::NAN))).collect::<Vec<_>>(), "dedup_max_sim")?
        } else {
            None
        };
        let dedup_chunks = match dedup_frames {
            None => vec![],
            Some(values) if has_chunk && c.chunk.iter().all(Option::is_some) => {
                let ids: Vec<i64> = c.chunk.iter().map(|v| v.unwrap()).collect();
                chunks_from_ids(&ids, &values)
            }
            Some(values) => {
                let fps =
                    fps.ok_or_else(|| table_error(path, "dedup_max_sim without dedup_chunk needs the dataset's fps"))?;
                let steps = timeline::steps_for_seconds(2.0, fps).map_err(|e| table_error(path, e.to_string()))?;
                let ranges =
                    timeline::dedup_chunks(values.len(), steps).map_err(|e| table_error(path, e.to_string()))?;
                ranges
                    .into_iter()
                    .map(|r| ChunkSimilarity { max_sim: chunk_value(&values[r.clone()]), start: r.start, end: r.end })
                    .collect()
            }
        };
        let keep = if has_keep && c.keep.iter().any(Option::is_some) {
            Some(c.keep.iter().map(|k| k.unwrap_or(true)).collect())
        } else {
            None
        };
        if let Some(s) = &subop {
            if let Some(f) = s.iter().position(|v| !v.is_finite()) {
                return Err(table_error(path, format!("episode {key}: subop_score is not finite at frame {f}")));
            }
        }
        episodes.push(EpisodeScoreSet { subop, dedup_chunks, keep, ..Default::default() });
    }
    Ok(DatasetScores { origin: format!("{} (sidecar)", path.display()), episodes })
}

/// The scoring settings a table records: a partial result's header, or the `scoring` entry
/// of the `scizor.settings` a sidecar written by `score` carries.
fn recorded_settings(path: &Path) -> Result<Option<serde_json::Value>, Error> {
    if let Some(header) = super::partial::read_header(path)? {
        return Ok(Some(header.settings));
    }
    let file = File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| table_error(path, format!("not a Parquet file: {e}")))?;
    let settings = builder.schema().metadata().get("scizor.settings").cloned();
    Ok(settings
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| v.get("scoring").cloned()))
}

/// Reads the score tables `paths` (files, or folders of `*.parquet` files) for `source`.
/// One table is read as `from_sidecar` does. Several are the shards of one scoring run: each
/// episode scored in exactly one of them, every episode in one, all made with the same
/// settings; percentiles are then taken over all of them together, as over one table.
pub fn from_sidecars(paths: &[std::path::PathBuf], source: &dyn Source) -> Result<DatasetScores, Error> {
    let files = super::partial::expand(paths)?;
    for path in &files {
        if super::partial::read_header(path)?.is_some_and(|h| h.needs_reduce()) {
            return Err(table_error(
                path,
                "a shard's partial result whose dedup is dataset-wide: finish the shards with \
                 `score IN --reduce PARTS --out scores.parquet` and prune with that",
            ));
        }
    }
    if let [one] = files.as_slice() {
        return from_sidecar(one, source);
    }
    let mut merged =
        DatasetScores { origin: String::new(), episodes: vec![EpisodeScoreSet::default(); source.episodes().len()] };
    let mut owner: Vec<Option<usize>> = vec![None; source.episodes().len()];
    let mut first_settings: Option<serde_json::Value> = None;
    for (n, path) in files.iter().enumerate() {
        let settings = recorded_settings(path)?;
        match (&first_settings, &settings) {
            (None, _) => first_settings = settings.clone().or(Some(serde_json::Value::Null)),
            (Some(first), Some(this)) if first != this && !first.is_null() => {
                return Err(table_error(
                    path,
                    format!("scored with other settings than {}; shards of one run must agree", files[0].display()),
                ))
            }
            _ => {}
        }
        let table = from_sidecar(path, source)?;
        for (ep, scores) in table.episodes.into_iter().enumerate() {
            if !scores.is_scored() {
                continue;
            }
            if let Some(other) = owner[ep] {
                return Err(table_error(
                    path,
                    format!(
                        "episode {} is also scored in {}; the tables must not overlap",
                        source.episodes()[ep].key,
                        files[other].display()
                    ),
                ));
            }
            owner[ep] = Some(n);
            merged.episodes[ep] = scores;
        }
    }
    if let Some(missing) = owner.iter().position(Option::is_none) {
        return Err(Error::Table {
            file: files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", "),
            message: format!(
                "episode {} is in none of these {} score tables: a shard is missing or failed",
                source.episodes()[missing].key,
                files.len()
            ),
        });
    }
    merged.origin =
        format!("{} sidecars ({} ... {})", files.len(), files[0].display(), files[files.len() - 1].display());
    Ok(merged)
}

/// A chunk's similarity from its frames: they should agree; if not, the largest counts.
fn chunk_value(values: &[f64]) -> f64 {
    values.iter().copied().filter(|v| !v.is_nan()).fold(f64::NAN, f64::max)
}

fn chunks_from_ids(ids: &[i64], values: &[f64]) -> Vec<ChunkSimilarity> {
    let mut chunks = Vec::new();
    let mut start = 0;
    for f in 1..=ids.len() {
        if f == ids.len() || ids[f] != ids[start] {
            chunks.push(ChunkSimilarity { start, end: f, max_sim: chunk_value(&values[start..f]) });
            start = f;
        }
    }
    chunks
}

/// Writes the sidecar table: one row per frame of every episode, scores broadcast from
/// chunks to frames, `keep` when a decision was made. `metadata` lands in the Parquet
/// key-value metadata (settings, thresholds, where the scores came from).
pub fn write_sidecar(
    path: &Path,
    source: &dyn Source,
    scores: &DatasetScores,
    keep: Option<&[Vec<bool>]>,
    metadata: Vec<(String, String)>,
) -> Result<(), Error> {
    // The columns every row has, decided before the first row is written.
    let has_window = scores.episodes.iter().any(|e| e.window.is_some());
    let has_similar = scores.episodes.iter().any(|e| e.dedup_most_similar.iter().any(Option::is_some));
    let mut fields = vec![
        Field::new("episode", DataType::Utf8, false),
        Field::new("frame", DataType::Int64, false),
        Field::new("subop_score", DataType::Float64, true),
        Field::new("dedup_max_sim", DataType::Float64, true),
        Field::new("dedup_chunk", DataType::Int64, true),
    ];
    if has_window {
        fields.push(Field::new("window_score", DataType::Float64, true));
    }
    if has_similar {
        fields.push(Field::new("dedup_most_similar", DataType::Utf8, true));
    }
    if keep.is_some() {
        fields.push(Field::new("keep", DataType::Boolean, true));
    }
    // Schema metadata: pyarrow shows it as `table.schema.metadata`, and the Parquet writer
    // also stores it in the file's key-value metadata.
    let schema = Arc::new(Schema::new(fields).with_metadata(metadata.into_iter().collect::<HashMap<String, String>>()));
    let out = File::create(path).map_err(|e| table_error(path, format!("cannot create: {e}")))?;
    let mut writer = ArrowWriter::try_new(out, schema.clone(), None).map_err(|e| table_error(path, e.to_string()))?;
    // One batch per episode: the writer encodes as it goes, so what is held is the encoded
    // row group, not every row's values.
    for (i, entry) in source.episodes().iter().enumerate() {
        let (s, len) = (&scores.episodes[i], entry.len);
        if len == 0 {
            continue;
        }
        let mut frame_chunk = vec![None; len];
        for (c, ch) in s.dedup_chunks.iter().enumerate() {
            let end = ch.end.min(len);
            frame_chunk[ch.start.min(end)..end].fill(Some(c));
        }
        let per_frame = |v: &Option<Vec<f64>>| Float64Array::from_iter((0..len).map(|f| v.as_ref().map(|v| v[f])));
        let mut columns: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from_iter_values(std::iter::repeat_n(entry.key.as_str(), len))),
            Arc::new(Int64Array::from_iter_values(0..len as i64)),
            Arc::new(per_frame(&s.subop)),
            Arc::new(Float64Array::from_iter(frame_chunk.iter().map(|c| c.map(|c| s.dedup_chunks[c].max_sim)))),
            Arc::new(Int64Array::from_iter(frame_chunk.iter().map(|c| c.map(|c| c as i64)))),
        ];
        if has_window {
            columns.push(Arc::new(per_frame(&s.window)));
        }
        if has_similar {
            let similar = frame_chunk.iter().map(|c| c.and_then(|c| s.dedup_most_similar.get(c).cloned().flatten()));
            columns.push(Arc::new(StringArray::from_iter(similar)));
        }
        if let Some(keep) = keep {
            columns.push(Arc::new(BooleanArray::from_iter((0..len).map(|f| Some(keep[i][f])))));
        }
        let batch = RecordBatch::try_new(schema.clone(), columns).map_err(|e| table_error(path, e.to_string()))?;
        writer.write(&batch).map_err(|e| table_error(path, e.to_string()))?;
    }
    let file = writer.into_inner().map_err(|e| table_error(path, e.to_string()))?;
    file.sync_all().map_err(|e| table_error(path, format!("cannot write to disk: {e}")))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunk_ids_group_consecutive_frames() {
        let chunks = chunks_from_ids(&[0, 0, 0, 1, 1, 2], &[0.1, 0.1, 0.1, 0.9, 0.9, f64::NAN]);
        assert_eq!(chunks.len(), 3);
        assert_eq!((chunks[1].start, chunks[1].end, chunks[1].max_sim), (3, 5, 0.9));
        assert!(chunks[2].max_sim.is_nan());
    }
}
