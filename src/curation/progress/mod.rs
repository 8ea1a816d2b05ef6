//! The self-supervised task-progress predictor (scizor-method.md §3), in candle on the CPU.
//!
//! Trained on the dataset itself: pairs of frames (t, t + dt) with dt drawn as the reference
//! draws it, labelled with the time bin of dt. At scoring time the model looks at every frame
//! and its goal frame 2 s ahead and returns bin probabilities, from which `subopt` computes
//! the per-transition score. A model is saved as safetensors plus a JSON config, so one
//! trained model can score other datasets.
//!
//! The frame encoder here is built in (a learned patch embedding trained with the predictor),
//! so nothing has to be downloaded. The reference's frozen DINOv2 encoder is not in this
//! version.

pub mod dinov2;
pub mod frames;
pub mod model;
pub mod train;

pub use model::{FrozenEncoder, ProgressConfig, ProgressModel};
pub use train::{predict_probabilities, train, FrameStore, TrainSettings};
