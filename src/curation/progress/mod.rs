//! The self-supervised task-progress predictor (scizor-method.md §3), in candle on the CPU.
//!
//! Trained on the dataset itself: pairs of frames (t, t + dt) with dt drawn as the reference
//! draws it, labelled with the time bin of dt. At scoring time the model looks at every frame
//! and its goal frame 2 s ahead and returns bin probabilities, from which `subopt` computes
//! the per-transition score. A model is saved as safetensors plus a JSON config, so one
//! trained model can score other datasets.
//!
//! The frame encoder is built in (a learned patch embedding trained with the predictor), so
//! nothing has to be downloaded, or the reference's frozen DINOv2 (`dinov2`), read from a
//! Hugging Face model folder; its frames are encoded once and the predictor trains on the
//! pooled tokens.

pub mod dinov2;
mod dinov2_cpu;
pub mod frames;
pub mod model;
pub mod state;
pub mod train;

pub use model::{FrozenEncoder, ProgressConfig, ProgressModel};
pub use train::{predict_probabilities, train, FrameStore, TrainSettings};

/// Where the encoder and the progress model run. CUDA needs a build with `--features cuda`
/// (candle's CUDA kernels, compiled with nvcc); without it, asking for CUDA is an error.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ComputeDevice {
    #[default]
    Cpu,
    Cuda(usize),
}

impl ComputeDevice {
    pub fn candle(&self) -> Result<candle_core::Device, String> {
        match self {
            Self::Cpu => Ok(candle_core::Device::Cpu),
            Self::Cuda(ordinal) => candle_core::Device::new_cuda(*ordinal).map_err(|e| {
                if cfg!(feature = "cuda") {
                    format!("CUDA device {ordinal}: {e}")
                } else {
                    format!("CUDA device {ordinal}: this build has no CUDA support; build with `cargo build --release --features cuda`")
                }
            }),
        }
    }
}
