//! Per-step columns: what one feature holds for every step of an episode.

use crate::dtype::DType;

/// A numeric tensor per step, all steps in one contiguous little-endian buffer.
///
/// One buffer per column (not one allocation per step) keeps an episode cheap to slice and to
/// hand to a writer; `step_shape` is the shape of one step (empty for a scalar per step).
#[derive(Clone, Debug, PartialEq)]
pub struct NumericColumn {
    pub dtype: DType,
    pub step_shape: Vec<usize>,
    pub data: Vec<u8>,
}

impl NumericColumn {
    pub fn new(dtype: DType, step_shape: Vec<usize>, data: Vec<u8>) -> Self {
        Self { dtype, step_shape, data }
    }

    /// Bytes of one step.
    pub fn step_bytes(&self) -> usize {
        self.step_shape.iter().product::<usize>() * self.dtype.size()
    }

    /// Number of steps held. A zero-sized step shape holds no bytes, so it reports 0.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.step_bytes()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The raw bytes of one step.
    pub fn step(&self, index: usize) -> Option<&[u8]> {
        let step = self.step_bytes();
        self.data.get(index * step..(index + 1) * step)
    }

    /// Copies steps `[start, end)` into a new column.
    pub fn slice(&self, start: usize, end: usize) -> NumericColumn {
        let step = self.step_bytes();
        NumericColumn {
            dtype: self.dtype,
            step_shape: self.step_shape.clone(),
            data: self.data[start * step..end * step].to_vec(),
        }
    }

    /// Every element widened to f64, for the maths of normalisation and scoring.
    pub fn to_f64(&self) -> Vec<f64> {
        let size = self.dtype.size();
        self.data
            .chunks_exact(size)
            .map(|b| match self.dtype {
                DType::Bool | DType::U8 => b[0] as f64,
                DType::I8 => b[0] as i8 as f64,
                DType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
                DType::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
                DType::F16 => f16_to_f64(u16::from_le_bytes([b[0], b[1]])),
                DType::U32 => u32::from_le_bytes(b.try_into().unwrap()) as f64,
                DType::I32 => i32::from_le_bytes(b.try_into().unwrap()) as f64,
                DType::F32 => f32::from_le_bytes(b.try_into().unwrap()) as f64,
                DType::U64 => u64::from_le_bytes(b.try_into().unwrap()) as f64,
                DType::I64 => i64::from_le_bytes(b.try_into().unwrap()) as f64,
                DType::F64 => f64::from_le_bytes(b.try_into().unwrap()),
            })
            .collect()
    }

    /// Builds an f64 column, the type scores and normalised actions are written in.
    pub fn from_f64(step_shape: Vec<usize>, values: &[f64]) -> Self {
        let data = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        Self { dtype: DType::F64, step_shape, data }
    }
}

/// IEEE half to f64 without a dependency; half floats occur in a few LeRobot datasets.
fn f16_to_f64(bits: u16) -> f64 {
    let sign = if bits & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exponent = ((bits >> 10) & 0x1f) as i32;
    let mantissa = (bits & 0x3ff) as f64;
    match exponent {
        0 => sign * mantissa * 2f64.powi(-24),
        31 if mantissa == 0.0 => sign * f64::INFINITY,
        31 => f64::NAN,
        e => sign * (1.0 + mantissa / 1024.0) * 2f64.powi(e - 15),
    }
}

/// What one feature holds for every step of an episode.
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// Numbers, including raw (decoded) images stored as uint8 H x W x C tensors.
    Numeric(NumericColumn),
    /// Encoded images (JPEG, PNG), one payload per step, kept byte-exact as read so a writer
    /// can pass them through without re-encoding.
    EncodedImages { format: String, frames: Vec<Vec<u8>> },
    /// Frames that live in a video file: the file and each step's presentation time.
    VideoFrames { file: std::path::PathBuf, timestamps: Vec<f64> },
    /// One string per step (language annotations per step, for instance).
    Text(Vec<String>),
}

impl Column {
    /// Number of steps the column holds.
    pub fn len(&self) -> usize {
        match self {
            Column::Numeric(c) => c.len(),
            Column::EncodedImages { frames, .. } => frames.len(),
            Column::VideoFrames { timestamps, .. } => timestamps.len(),
            Column::Text(t) => t.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_column_slices_whole_steps() {
        let values: Vec<f64> = (0..12).map(|v| v as f64).collect();
        let col = NumericColumn::from_f64(vec![3], &values);
        assert_eq!(col.len(), 4);
        assert_eq!(col.step_bytes(), 24);
        let part = col.slice(1, 3);
        assert_eq!(part.to_f64(), vec![3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        assert_eq!(col.step(3).unwrap(), &col.data[72..96]);
        assert!(col.step(4).is_none());
    }

    #[test]
    fn widening_reads_every_dtype() {
        let col = NumericColumn::new(DType::I16, vec![], vec![0xff, 0xff, 0x02, 0x00]);
        assert_eq!(col.to_f64(), vec![-1.0, 2.0]);
        let half = NumericColumn::new(DType::F16, vec![], vec![0x00, 0x3c, 0x00, 0xc0]);
        assert_eq!(half.to_f64(), vec![1.0, -2.0]);
        let f = NumericColumn::new(DType::F32, vec![], 1.5f32.to_le_bytes().to_vec());
        assert_eq!(f.to_f64(), vec![1.5]);
    }
}
