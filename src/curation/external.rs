//! Inputs computed outside scizor-convert: per-frame progress probabilities from a model
//! runner (the released SCIZOR checkpoint, say) and per-chunk video embeddings (Cosmos, say),
//! as Parquet tables keyed like the sidecar.
//!
//! - probabilities: `episode` (utf8), `frame` (int64), `probs` (list of float, one per time
//!   bin): the model's output for frame i against its goal frame min(i + W, L - 1);
//! - embeddings: `episode` (utf8), `start` (int64, the chunk's first frame), `embedding`
//!   (list of float), one row per dedup chunk; or a 2-D `.npy` array (`np.save`, float32 or
//!   float64) with one row per dedup chunk in dataset order: episodes as the dataset lists
//!   them, chunks by start frame.

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use crate::error::Error;
use arrow::array::{Array, Float64Array, Int64Array, ListArray, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use scizor_episode::Source;

fn table_error(file: &Path, message: impl Into<String>) -> Error {
    Error::Table { file: file.display().to_string(), message: message.into() }
}

/// Rows of a (episode, position, vector) table, grouped by source episode index.
type Rows = Vec<HashMap<usize, Vec<f64>>>;

fn read_vectors(path: &Path, source: &dyn Source, position: &str, vector: &str) -> Result<Rows, Error> {
    let file = File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| table_error(path, format!("not a Parquet file: {e}")))?
        .build()
        .map_err(|e| table_error(path, format!("cannot read: {e}")))?;
    let index: HashMap<&str, usize> = source.episodes().iter().enumerate().map(|(i, e)| (e.key.as_str(), i)).collect();
    let mut rows: Rows = vec![HashMap::new(); source.episodes().len()];
    let list_of_f64 = DataType::List(Arc::new(Field::new_list_field(DataType::Float64, true)));
    for batch in reader {
        let batch: RecordBatch = batch.map_err(|e| table_error(path, format!("cannot read a row group: {e}")))?;
        let get = |name: &str, want: &DataType| {
            let col = batch.column_by_name(name).ok_or_else(|| table_error(path, format!("missing column {name}")))?;
            arrow::compute::cast(col, want)
                .map_err(|e| table_error(path, format!("column {name} cannot be read as {want}: {e}")))
        };
        let episodes = get("episode", &DataType::Utf8)?;
        let positions = get(position, &DataType::Int64)?;
        let vectors = get(vector, &list_of_f64)?;
        let episodes = episodes.as_any().downcast_ref::<StringArray>().expect("utf8");
        let positions = positions.as_any().downcast_ref::<Int64Array>().expect("int64");
        let vectors = vectors.as_any().downcast_ref::<ListArray>().expect("list");
        for row in 0..batch.num_rows() {
            if episodes.is_null(row) || positions.is_null(row) || vectors.is_null(row) {
                return Err(table_error(path, format!("row {row}: null value")));
            }
            let key = episodes.value(row);
            let &ep = index.get(key).ok_or_else(|| {
                table_error(path, format!("episode {key} is not in {}", source.info().path.display()))
            })?;
            let at = positions.value(row);
            let len = source.episodes()[ep].len;
            if at < 0 || at as usize >= len {
                return Err(table_error(path, format!("episode {key}: {position} {at} is outside its {len} frames")));
            }
            let values = vectors.value(row);
            let values = values.as_any().downcast_ref::<Float64Array>().expect("f64");
            if values.null_count() > 0 {
                return Err(table_error(path, format!("episode {key}: {position} {at}: {vector} holds nulls")));
            }
            if rows[ep].insert(at as usize, values.values().to_vec()).is_some() {
                return Err(table_error(path, format!("episode {key}: {position} {at} appears twice")));
            }
        }
    }
    Ok(rows)
}

/// Per episode, one probability vector per frame; an episode without rows gets none and is
/// left unscored, one with rows must have every frame.
pub fn read_probabilities(path: &Path, source: &dyn Source) -> Result<Vec<Option<Vec<Vec<f64>>>>, Error> {
    let rows = read_vectors(path, source, "frame", "probs")?;
    rows.into_iter()
        .enumerate()
        .map(|(ep, mut frames)| {
            if frames.is_empty() {
                return Ok(None);
            }
            let entry = &source.episodes()[ep];
            (0..entry.len)
                .map(|f| {
                    frames.remove(&f).ok_or_else(|| {
                        table_error(
                            path,
                            format!(
                                "episode {}: no probabilities for frame {f}; a scored episode needs every frame",
                                entry.key
                            ),
                        )
                    })
                })
                .collect::<Result<Vec<_>, _>>()
                .map(Some)
        })
        .collect()
}

/// Per episode, the embedding of each chunk of `chunk_steps` frames, keyed by the chunk's
/// first frame: from a Parquet table, or a `.npy` array whose rows follow the dataset's chunks.
pub fn read_embeddings(
    path: &Path,
    source: &dyn Source,
    chunk_steps: usize,
) -> Result<Vec<HashMap<usize, Vec<f64>>>, Error> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy")) {
        return read_embedding_array(path, source, chunk_steps);
    }
    read_vectors(path, source, "start", "embedding")
}

fn read_embedding_array(path: &Path, source: &dyn Source, chunk_steps: usize) -> Result<Rows, Error> {
    let bytes = std::fs::read(path).map_err(|e| table_error(path, format!("cannot read: {e}")))?;
    let (dims, values) = scizor_episode::npy::read(path, &bytes)?;
    let [rows, width] = dims[..] else {
        return Err(table_error(path, format!("embeddings must be 2-D (chunks x values), the shape is {dims:?}")));
    };
    let mut starts = Vec::with_capacity(source.episodes().len());
    for entry in source.episodes() {
        let chunks = crate::normalize::timeline::dedup_chunks(entry.len, chunk_steps)
            .map_err(|e| table_error(path, e.to_string()))?;
        starts.push(chunks.into_iter().map(|c| c.start).collect::<Vec<_>>());
    }
    let expected: usize = starts.iter().map(Vec::len).sum();
    if rows != expected {
        return Err(table_error(
            path,
            format!("{rows} rows, but the dataset has {expected} chunks of {chunk_steps} steps (one row per chunk, episodes in dataset order)"),
        ));
    }
    let mut next = values.chunks_exact(width.max(1));
    Ok(starts
        .into_iter()
        .map(|episode| {
            episode.into_iter().map(|start| (start, next.next().map(<[f64]>::to_vec).unwrap_or_default())).collect()
        })
        .collect())
}
