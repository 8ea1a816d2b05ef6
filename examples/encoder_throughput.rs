//! Scoring throughput of each frame encoder, in frames per second, printed as one JSON line
//! per measurement (bench/run_encoder_bench.sh runs it beside transformers' DINOv2 in PyTorch,
//! bench/dinov2_torch_throughput.py, on the same weights and frame size).
//!
//!   cargo run --release --example encoder_throughput -- --models bench/out/encoders --frames 64 --size 224
//!
//! DINOv2 speed does not depend on the weights' values, so the models are the hub's shapes
//! (small, base, large) with random weights, written once under `--models` in Hugging Face
//! layout. Measured: the DINOv2 forward pass and pooling of `encode_frames`, the progress
//! predictor on those pooled tokens, and the built-in model (patch embedding + predictor) on
//! its 64 px frames, each after one warm-up batch.

use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use scizor_convert::curation::dedup::SplitMix64;
use scizor_convert::curation::progress::dinov2::Dinov2;
use scizor_convert::curation::progress::frames::EpisodeFrames;
use scizor_convert::curation::progress::train::encode_frames;
use scizor_convert::curation::progress::{
    predict_probabilities, FrameStore, FrozenEncoder, ProgressConfig, ProgressModel,
};
use scizor_convert::curation::subopt::REFERENCE_BIN_EDGES;

/// (name, hidden, layers, heads) of facebook/dinov2-{small,base,large}.
const SHAPES: [(&str, usize, usize, usize); 3] =
    [("small", 384, 12, 6), ("base", 768, 12, 12), ("large", 1024, 24, 16)];

fn write_random_model(dir: &Path, hidden: usize, layers: usize, heads: usize) -> candle_core::Result<()> {
    if dir.join("model.safetensors").exists() {
        return Ok(());
    }
    std::fs::create_dir_all(dir)?;
    let config = serde_json::json!({
        "model_type": "dinov2", "architectures": ["Dinov2Model"], "hidden_size": hidden,
        "num_hidden_layers": layers, "num_attention_heads": heads, "mlp_ratio": 4, "patch_size": 14,
        "image_size": 518, "layer_norm_eps": 1e-6, "layerscale_value": 1.0, "num_channels": 3,
        "qkv_bias": true, "use_swiglu_ffn": false, "hidden_act": "gelu", "use_mask_token": true,
        "hidden_dropout_prob": 0.0, "attention_probs_dropout_prob": 0.0, "drop_path_rate": 0.0,
        "initializer_range": 0.02, "apply_layernorm": true,
    });
    std::fs::write(dir.join("config.json"), serde_json::to_string_pretty(&config).unwrap())?;
    let d = &Device::Cpu;
    let r = |shape: &[usize]| Tensor::randn(0f32, 0.02, shape, d);
    let mut t = std::collections::HashMap::new();
    t.insert("embeddings.cls_token".to_string(), r(&[1, 1, hidden])?);
    t.insert("embeddings.mask_token".to_string(), r(&[1, hidden])?);
    t.insert("embeddings.position_embeddings".to_string(), r(&[1, 37 * 37 + 1, hidden])?);
    t.insert("embeddings.patch_embeddings.projection.weight".to_string(), r(&[hidden, 3, 14, 14])?);
    t.insert("embeddings.patch_embeddings.projection.bias".to_string(), r(&[hidden])?);
    for i in 0..layers {
        let p = format!("encoder.layer.{i}");
        for name in [
            "attention.attention.query",
            "attention.attention.key",
            "attention.attention.value",
            "attention.output.dense",
        ] {
            t.insert(format!("{p}.{name}.weight"), r(&[hidden, hidden])?);
            t.insert(format!("{p}.{name}.bias"), r(&[hidden])?);
        }
        t.insert(format!("{p}.mlp.fc1.weight"), r(&[4 * hidden, hidden])?);
        t.insert(format!("{p}.mlp.fc1.bias"), r(&[4 * hidden])?);
        t.insert(format!("{p}.mlp.fc2.weight"), r(&[hidden, 4 * hidden])?);
        t.insert(format!("{p}.mlp.fc2.bias"), r(&[hidden])?);
        for name in ["norm1", "norm2"] {
            t.insert(format!("{p}.{name}.weight"), Tensor::ones(hidden, DType::F32, d)?);
            t.insert(format!("{p}.{name}.bias"), Tensor::zeros(hidden, DType::F32, d)?);
        }
        t.insert(format!("{p}.layer_scale1.lambda1"), Tensor::ones(hidden, DType::F32, d)?);
        t.insert(format!("{p}.layer_scale2.lambda1"), Tensor::ones(hidden, DType::F32, d)?);
    }
    t.insert("layernorm.weight".to_string(), Tensor::ones(hidden, DType::F32, d)?);
    t.insert("layernorm.bias".to_string(), Tensor::zeros(hidden, DType::F32, d)?);
    candle_core::safetensors::save(&t, dir.join("model.safetensors"))
}

fn frames(count: usize, size: usize, seed: u64) -> Vec<Vec<u8>> {
    let mut rng = SplitMix64::new(seed);
    (0..count).map(|_| (0..size * size * 3).map(|_| (rng.next_u64() >> 56) as u8).collect()).collect()
}

fn line(encoder: &str, stage: &str, size: usize, count: usize, seconds: f64) {
    println!(
        "{}",
        serde_json::json!({"tool": "scizor-convert", "encoder": encoder, "stage": stage, "size": size,
            "frames": count, "seconds": seconds, "frames_per_s": count as f64 / seconds})
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let get = |flag: &str, default: &str| -> String {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
            .unwrap_or_else(|| default.to_string())
    };
    let models = PathBuf::from(get("--models", "bench/out/encoders"));
    let count: usize = get("--frames", "64").parse()?;
    let size: usize = get("--size", "224").parse()?;
    let variants = get("--variants", "small,base,large");
    let window = 10; // the goal frame's distance does not change the cost

    // The built-in model: patch embedding and predictor on 32 px frames.
    let config = ProgressConfig::small(REFERENCE_BIN_EDGES.to_vec());
    let builtin = ProgressModel::seeded(config.clone(), 0, &Device::Cpu)?;
    let side = config.image_size;
    let store = FrameStore::from_frames(vec![EpisodeFrames { size: side, frames: frames(count * 8, side, 1) }], 20.0);
    predict_probabilities(&builtin, &store, window)?;
    let start = Instant::now();
    predict_probabilities(&builtin, &store, window)?;
    line("built-in", "predictor (patch embedding + predictor)", side, count * 8, start.elapsed().as_secs_f64());

    let input = frames(count, size, 2);
    for (name, hidden, layers, heads) in SHAPES.iter().filter(|s| variants.split(',').any(|v| v == s.0)) {
        let dir = models.join(format!("dinov2-{name}-random"));
        write_random_model(&dir, *hidden, *layers, *heads)?;
        let encoder = Dinov2::load(&dir, &Device::Cpu)?;
        let setup = FrozenEncoder {
            folder: dir.display().to_string(),
            dinov2: encoder.config.clone(),
            image_size: size,
            pool: 4,
        };
        encode_frames(&encoder, &input[..16.min(count)], &setup)?;
        let start = Instant::now();
        let tokens = encode_frames(&encoder, &input, &setup)?;
        line(&format!("dinov2-{name}"), "encoder (forward + pooling)", size, count, start.elapsed().as_secs_f64());

        let config = ProgressConfig { frozen_encoder: Some(setup), ..config.clone() };
        let predictor = ProgressModel::seeded(config, 0, &Device::Cpu)?;
        let repeated: Vec<Vec<f32>> = tokens.iter().cycle().take(count * 8).cloned().collect();
        let episodes = vec![EpisodeFrames { size: 32, frames: vec![Vec::new(); repeated.len()] }];
        let store = FrameStore {
            features: Some(vec![repeated]),
            token_width: *hidden,
            ..FrameStore::from_frames(episodes, 20.0)
        };
        predict_probabilities(&predictor, &store, window)?;
        let start = Instant::now();
        predict_probabilities(&predictor, &store, window)?;
        line(&format!("dinov2-{name}"), "predictor on pooled tokens", size, count * 8, start.elapsed().as_secs_f64());
    }
    Ok(())
}
