//! Frame Parquet files: one episode's rows out of a data file, Arrow columns to neutral
//! columns and back.
//!
//! lerobot writes fixed-size lists (`Sequence(length=n)`), its v2.1→v3.0 converter writes
//! variable lists of the same length, and images are HF `Image()` structs
//! `{bytes, path}`; all three are read here, and the writer emits lerobot's native form.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int16Array,
    Int32Array, Int64Array, Int8Array, RecordBatch, StringArray, StructArray, UInt16Array, UInt32Array, UInt64Array,
    UInt8Array,
};
use arrow::buffer::{BooleanBuffer, Buffer, ScalarBuffer};
use arrow::datatypes::{DataType, Field, Fields};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::file::statistics::Statistics;
use scizor_episode::{Column, DType, DriverError, NumericColumn};

/// The rows of one episode (`episode_index == episode`) of a data file, reading only the
/// row groups whose statistics admit it (lerobot writes one row group per episode).
pub fn read_episode_rows(path: &Path, episode: i64) -> Result<Option<RecordBatch>, DriverError> {
    let file = File::open(path).map_err(|e| DriverError::new(path, format!("cannot open the data file: {e}")))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| DriverError::new(path, format!("not a readable Parquet file: {e}")))?;
    let meta = builder.metadata().clone();
    let schema = builder.parquet_schema();
    let column = (0..schema.num_columns()).find(|&c| schema.column(c).path().string() == "episode_index");
    let groups: Vec<usize> = (0..meta.num_row_groups())
        .filter(|&g| match column.and_then(|c| meta.row_group(g).column(c).statistics()) {
            Some(Statistics::Int64(s)) => match (s.min_opt(), s.max_opt()) {
                (Some(&lo), Some(&hi)) => lo <= episode && episode <= hi,
                _ => true,
            },
            _ => true,
        })
        .collect();
    let reader = builder
        .with_row_groups(groups)
        .with_batch_size(1 << 16)
        .build()
        .map_err(|e| DriverError::new(path, format!("cannot read: {e}")))?;
    let mut parts = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| DriverError::new(path, format!("cannot read: {e}")))?;
        let index = batch
            .column_by_name("episode_index")
            .ok_or_else(|| DriverError::new(path, "no episode_index column").key("episode_index"))?;
        let index = arrow::compute::cast(index, &DataType::Int64)
            .map_err(|e| DriverError::new(path, e.to_string()).key("episode_index"))?;
        let mask: BooleanArray =
            index.as_primitive::<arrow::datatypes::Int64Type>().iter().map(|v| Some(v == Some(episode))).collect();
        let filtered =
            arrow::compute::filter_record_batch(&batch, &mask).map_err(|e| DriverError::new(path, e.to_string()))?;
        if filtered.num_rows() > 0 {
            parts.push(filtered);
        }
    }
    if parts.is_empty() {
        return Ok(None);
    }
    let schema = parts[0].schema();
    arrow::compute::concat_batches(&schema, &parts).map(Some).map_err(|e| DriverError::new(path, e.to_string()))
}

pub fn dtype_from_name(name: &str) -> Option<DType> {
    Some(match name {
        "bool" => DType::Bool,
        "uint8" => DType::U8,
        "uint16" => DType::U16,
        "uint32" => DType::U32,
        "uint64" => DType::U64,
        "int8" => DType::I8,
        "int16" => DType::I16,
        "int32" => DType::I32,
        "int64" => DType::I64,
        "float16" => DType::F16,
        "float32" => DType::F32,
        "float64" => DType::F64,
        _ => return None,
    })
}

fn dtype_of_arrow(t: &DataType) -> Option<DType> {
    Some(match t {
        DataType::Boolean => DType::Bool,
        DataType::UInt8 => DType::U8,
        DataType::UInt16 => DType::U16,
        DataType::UInt32 => DType::U32,
        DataType::UInt64 => DType::U64,
        DataType::Int8 => DType::I8,
        DataType::Int16 => DType::I16,
        DataType::Int32 => DType::I32,
        DataType::Int64 => DType::I64,
        DataType::Float16 => DType::F16,
        DataType::Float32 => DType::F32,
        DataType::Float64 => DType::F64,
        _ => return None,
    })
}

/// One Arrow column of `rows` steps as a neutral column. Lists become a step shape; every
/// row must have the same shape, which is what LeRobot's `shape` promises.
pub fn column_from_arrow(array: &dyn Array) -> Result<Column, String> {
    let rows = array.len();
    if array.null_count() > 0 {
        return Err(format!("{} null values", array.null_count()));
    }
    match array.data_type() {
        DataType::Utf8 => {
            Ok(Column::Text(array.as_string::<i32>().iter().map(|s| s.unwrap_or_default().to_string()).collect()))
        }
        DataType::LargeUtf8 => {
            Ok(Column::Text(array.as_string::<i64>().iter().map(|s| s.unwrap_or_default().to_string()).collect()))
        }
        DataType::Struct(_) => {
            let s = array.as_struct();
            let bytes = s.column_by_name("bytes").ok_or("an image struct without a bytes field")?;
            let frames: Vec<Vec<u8>> = match bytes.data_type() {
                DataType::Binary => bytes.as_binary::<i32>().iter().map(|b| b.unwrap_or_default().to_vec()).collect(),
                DataType::LargeBinary => {
                    bytes.as_binary::<i64>().iter().map(|b| b.unwrap_or_default().to_vec()).collect()
                }
                t => return Err(format!("image bytes of type {t}")),
            };
            let format = frames.first().map(|f| image_format(f)).unwrap_or("png").to_string();
            Ok(Column::EncodedImages { format, frames })
        }
        _ => {
            let (dtype, shape, data) = flatten_numeric(array)?;
            let step: usize = shape.iter().product();
            if step * rows != data.len() / dtype.size() {
                return Err("rows of different lengths".into());
            }
            Ok(Column::Numeric(NumericColumn::new(dtype, shape, data)))
        }
    }
}

/// Little-endian bytes of a primitive or (nested) list column, and its per-row shape.
fn flatten_numeric(array: &dyn Array) -> Result<(DType, Vec<usize>, Vec<u8>), String> {
    let rows = array.len();
    let (values, inner_len): (ArrayRef, Option<usize>) = match array.data_type() {
        DataType::FixedSizeList(_, n) => {
            let l = array.as_fixed_size_list();
            (l.values().slice(l.offset() * *n as usize, rows * *n as usize), Some(*n as usize))
        }
        DataType::List(_) => uniform_list(array.as_list::<i32>())?,
        DataType::LargeList(_) => uniform_list(array.as_list::<i64>())?,
        t => {
            let dtype = dtype_of_arrow(t).ok_or_else(|| format!("unsupported Arrow type {t}"))?;
            return Ok((dtype, Vec::new(), primitive_bytes(array, dtype)?));
        }
    };
    let n = inner_len.unwrap_or(0);
    if values.null_count() > 0 {
        return Err("null list elements".into());
    }
    let (dtype, inner_shape, data) = flatten_numeric(values.as_ref())?;
    let mut shape = vec![n];
    // A nested list's elements are themselves rows: its shape is this row's remaining axes.
    shape.extend(inner_shape);
    Ok((dtype, shape, data))
}

/// The values of a variable list whose rows all have one length, and that length.
fn uniform_list<O: arrow::array::OffsetSizeTrait>(
    l: &arrow::array::GenericListArray<O>,
) -> Result<(ArrayRef, Option<usize>), String> {
    let offsets: Vec<usize> = l.value_offsets().iter().map(|o| o.as_usize()).collect();
    let n = offsets.windows(2).next().map_or(0, |w| w[1] - w[0]);
    if offsets.windows(2).any(|w| w[1] - w[0] != n) {
        return Err("list rows of different lengths".into());
    }
    let (start, end) = (offsets[0], offsets[offsets.len() - 1]);
    Ok((l.values().slice(start, end - start), Some(n)))
}

fn primitive_bytes(array: &dyn Array, dtype: DType) -> Result<Vec<u8>, String> {
    if dtype == DType::Bool {
        return Ok(array.as_boolean().iter().map(|v| v.unwrap_or(false) as u8).collect());
    }
    let data = array.to_data();
    let buffer = &data.buffers()[0];
    let size = dtype.size();
    let start = data.offset() * size;
    Ok(buffer.as_slice()[start..start + array.len() * size].to_vec())
}

/// The format of an encoded image from its signature.
pub fn image_format(bytes: &[u8]) -> &'static str {
    if bytes.starts_with(&[0x89, b'P', b'N', b'G']) {
        "png"
    } else if bytes.starts_with(&[0xff, 0xd8]) {
        "jpeg"
    } else {
        "unknown"
    }
}

/// A neutral numeric column as the Arrow array lerobot writes: a scalar per row for a
/// per-step scalar, `fixed_size_list<element>[n]` for a vector, nested fixed lists above.
pub fn numeric_to_arrow(col: &NumericColumn) -> ArrayRef {
    let rows = col.len();
    let flat = primitive_array(col.dtype, &col.data);
    let mut array = flat;
    for &dim in col.step_shape.iter().rev() {
        let field = Arc::new(Field::new("element", array.data_type().clone(), true));
        array = Arc::new(FixedSizeListArray::new(field, dim as i32, array, None));
    }
    debug_assert_eq!(array.len(), rows.max(if col.step_shape.is_empty() { 0 } else { array.len() }));
    array
}

fn primitive_array(dtype: DType, data: &[u8]) -> ArrayRef {
    macro_rules! prim {
        ($t:ty, $a:ty) => {{
            let values: Vec<$t> = data
                .chunks_exact(std::mem::size_of::<$t>())
                .map(|b| <$t>::from_le_bytes(b.try_into().unwrap()))
                .collect();
            Arc::new(<$a>::new(ScalarBuffer::from(values), None)) as ArrayRef
        }};
    }
    match dtype {
        DType::Bool => {
            Arc::new(BooleanArray::new(BooleanBuffer::from(data.iter().map(|&b| b != 0).collect::<Vec<_>>()), None))
        }
        DType::U8 => Arc::new(UInt8Array::new(ScalarBuffer::from(Buffer::from_slice_ref(data)), None)),
        DType::U16 => prim!(u16, UInt16Array),
        DType::U32 => prim!(u32, UInt32Array),
        DType::U64 => prim!(u64, UInt64Array),
        DType::I8 => prim!(i8, Int8Array),
        DType::I16 => prim!(i16, Int16Array),
        DType::I32 => prim!(i32, Int32Array),
        DType::I64 => prim!(i64, Int64Array),
        // Half floats are widened: arrow-rs writes them, but lerobot's stats code and HF
        // datasets handle float32 everywhere.
        DType::F16 | DType::F32 => {
            if dtype == DType::F16 {
                let wide = NumericColumn::new(DType::F16, vec![], data.to_vec()).to_f64();
                Arc::new(Float32Array::from(wide.into_iter().map(|v| v as f32).collect::<Vec<_>>()))
            } else {
                prim!(f32, Float32Array)
            }
        }
        DType::F64 => prim!(f64, Float64Array),
    }
}

/// HF `Image()` storage: `struct<bytes: binary, path: string>`, path null as lerobot embeds.
pub fn images_to_arrow(frames: &[Vec<u8>]) -> ArrayRef {
    let bytes: ArrayRef = Arc::new(BinaryArray::from_iter_values(frames.iter().map(|f| f.as_slice())));
    let path: ArrayRef = Arc::new(StringArray::from(vec![None::<&str>; frames.len()]));
    let fields =
        Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)]);
    Arc::new(StructArray::new(fields, vec![bytes, path], None))
}

pub fn text_to_arrow(values: &[String]) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(values.iter()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vectors_round_trip_through_fixed_lists() {
        let values: Vec<f32> = (0..12).map(|v| v as f32 * 0.5).collect();
        let col = NumericColumn::new(DType::F32, vec![3], values.iter().flat_map(|v| v.to_le_bytes()).collect());
        let array = numeric_to_arrow(&col);
        assert_eq!(array.len(), 4);
        assert_eq!(
            array.data_type(),
            &DataType::FixedSizeList(Arc::new(Field::new("element", DataType::Float32, true)), 3)
        );
        let Column::Numeric(back) = column_from_arrow(array.as_ref()).unwrap() else { panic!("not numeric") };
        assert_eq!(back, col);
        // The same values as a variable list (the v2.1 -> v3.0 converter's form) read alike.
        let list =
            arrow::compute::cast(&array, &DataType::List(Arc::new(Field::new("element", DataType::Float32, true))))
                .unwrap();
        let Column::Numeric(from_list) = column_from_arrow(list.as_ref()).unwrap() else { panic!("not numeric") };
        assert_eq!(from_list, col);
        // Rows of different lengths are refused, not silently reshaped.
        let ragged = arrow::array::ListArray::from_iter_primitive::<arrow::datatypes::Float32Type, _, _>(vec![
            Some(vec![Some(1.0), Some(2.0)]),
            Some(vec![Some(3.0)]),
        ]);
        assert!(column_from_arrow(&ragged).is_err());
    }

    #[test]
    fn scalars_and_images_convert() {
        let col = NumericColumn::new(DType::I64, vec![], [5i64, 6, 7].iter().flat_map(|v| v.to_le_bytes()).collect());
        let array = numeric_to_arrow(&col);
        assert_eq!(array.data_type(), &DataType::Int64);
        let Column::Numeric(back) = column_from_arrow(array.as_ref()).unwrap() else { panic!() };
        assert_eq!(back.to_f64(), vec![5.0, 6.0, 7.0]);
        let png = vec![0x89, b'P', b'N', b'G', 1, 2, 3];
        let images = images_to_arrow(&[png.clone(), png.clone()]);
        let Column::EncodedImages { format, frames } = column_from_arrow(images.as_ref()).unwrap() else { panic!() };
        assert_eq!(format, "png");
        assert_eq!(frames, vec![png.clone(), png]);
    }
}
