//! DINOv2 (Oquab et al., 2023) as a frozen frame encoder, read from a Hugging Face model folder
//! (`config.json` + `model.safetensors`, as `Dinov2Model.save_pretrained` writes them and the
//! hub cache holds them). The reference SCIZOR feeds `facebook/dinov2-base` tokens to its
//! progress predictor (scizor-method.md §3.1); this is the same network in candle, checked
//! against transformers' implementation by `tests/dinov2_parity` on small random weights
//! (testdata/dinov2_tiny, made by testdata/generate_dinov2_tiny.py).
//!
//! Why our own module rather than candle-transformers' dinov2: that one reads the original
//! facebookresearch checkpoint layout and a fixed 518 px grid, while users hold the Hugging Face
//! layout and our frames are 84 to 224 px, which needs transformers' bicubic interpolation of
//! the position embeddings to give the same tokens.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{conv2d, layer_norm, linear, Conv2d, Conv2dConfig, LayerNorm, Linear, VarBuilder};

use super::dinov2_cpu::{self, BlockWeights, CpuBlock, Scratch};

/// The fields of a Hugging Face `Dinov2Config` that shape the network.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct Dinov2Config {
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub mlp_ratio: f64,
    pub patch_size: usize,
    pub image_size: usize,
    pub layer_norm_eps: f64,
    #[serde(default = "default_channels")]
    pub num_channels: usize,
    #[serde(default = "default_true")]
    pub qkv_bias: bool,
    #[serde(default)]
    pub use_swiglu_ffn: bool,
    #[serde(default = "default_act")]
    pub hidden_act: String,
}

fn default_channels() -> usize {
    3
}
fn default_true() -> bool {
    true
}
fn default_act() -> String {
    "gelu".into()
}

struct Layer {
    norm1: LayerNorm,
    query: Linear,
    key: Linear,
    value: Linear,
    output: Linear,
    scale1: Tensor,
    norm2: LayerNorm,
    fc1: Linear,
    fc2: Linear,
    scale2: Tensor,
    heads: usize,
}

impl Layer {
    fn new(cfg: &Dinov2Config, vb: VarBuilder) -> candle_core::Result<Self> {
        let h = cfg.hidden_size;
        let attention = vb.pp("attention");
        let qkv = |name: &str| -> candle_core::Result<Linear> {
            let vb = attention.pp("attention").pp(name);
            if cfg.qkv_bias {
                linear(h, h, vb)
            } else {
                candle_nn::linear_no_bias(h, h, vb)
            }
        };
        let inner = (h as f64 * cfg.mlp_ratio) as usize;
        Ok(Self {
            norm1: layer_norm(h, cfg.layer_norm_eps, vb.pp("norm1"))?,
            query: qkv("query")?,
            key: qkv("key")?,
            value: qkv("value")?,
            output: linear(h, h, attention.pp("output").pp("dense"))?,
            scale1: vb.pp("layer_scale1").get(h, "lambda1")?,
            norm2: layer_norm(h, cfg.layer_norm_eps, vb.pp("norm2"))?,
            fc1: linear(h, inner, vb.pp("mlp").pp("fc1"))?,
            fc2: linear(inner, h, vb.pp("mlp").pp("fc2"))?,
            scale2: vb.pp("layer_scale2").get(h, "lambda1")?,
            heads: cfg.num_attention_heads,
        })
    }

    /// `x` is [batch * tokens, hidden]: every linear layer is then one large matrix product
    /// rather than one per frame.
    fn forward(&self, x: &Tensor, b: usize, n: usize) -> candle_core::Result<Tensor> {
        let h = x.dim(1)?;
        let dh = h / self.heads;
        let y = self.norm1.forward(x)?;
        let split = |t: Tensor| t.reshape((b, n, self.heads, dh))?.transpose(1, 2)?.contiguous();
        let q = split((self.query.forward(&y)? / (dh as f64).sqrt())?)?;
        let k = split(self.key.forward(&y)?)?;
        let v = split(self.value.forward(&y)?)?;
        let scores = q.matmul(&k.transpose(2, 3)?.contiguous()?)?;
        let attended = candle_nn::ops::softmax_last_dim(&scores)?.matmul(&v)?;
        let attended = attended.transpose(1, 2)?.contiguous()?.reshape((b * n, h))?;
        let x = (x + self.output.forward(&attended)?.broadcast_mul(&self.scale1)?)?;
        let y = self.fc2.forward(&self.fc1.forward(&self.norm2.forward(&x)?)?.gelu_erf()?)?;
        x + y.broadcast_mul(&self.scale2)?
    }
}

fn vector(vb: &VarBuilder, shape: impl Into<candle_core::Shape>, name: &str) -> candle_core::Result<Vec<f32>> {
    vb.get(shape, name)?.flatten_all()?.to_vec1::<f32>()
}

fn norm_weights(h: usize, vb: VarBuilder) -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
    Ok((vector(&vb, h, "weight")?, vector(&vb, h, "bias")?))
}

/// One block's weights as plain vectors, under the names transformers' `Dinov2Layer` saves.
fn block_weights(cfg: &Dinov2Config, vb: VarBuilder) -> candle_core::Result<BlockWeights> {
    let h = cfg.hidden_size;
    let inner = (h as f64 * cfg.mlp_ratio) as usize;
    let dense = |vb: VarBuilder, out: usize, input: usize, bias: bool| -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
        let b = if bias { vector(&vb, out, "bias")? } else { vec![0.0; out] };
        Ok((vector(&vb, (out, input), "weight")?, b))
    };
    let attention = vb.pp("attention").pp("attention");
    Ok(BlockWeights {
        norm1: norm_weights(h, vb.pp("norm1"))?,
        query: dense(attention.pp("query"), h, h, cfg.qkv_bias)?,
        key: dense(attention.pp("key"), h, h, cfg.qkv_bias)?,
        value: dense(attention.pp("value"), h, h, cfg.qkv_bias)?,
        output: dense(vb.pp("attention").pp("output").pp("dense"), h, h, true)?,
        scale1: vector(&vb.pp("layer_scale1"), h, "lambda1")?,
        norm2: norm_weights(h, vb.pp("norm2"))?,
        fc1: dense(vb.pp("mlp").pp("fc1"), inner, h, true)?,
        fc2: dense(vb.pp("mlp").pp("fc2"), h, inner, true)?,
        scale2: vector(&vb.pp("layer_scale2"), h, "lambda1")?,
    })
}

/// Which implementation runs the transformer blocks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Blocks {
    /// candle's ops: any device (CUDA included).
    Candle,
    /// `dinov2_cpu`: plain f32 buffers and strided products, the faster CPU path.
    Cpu,
}

enum LoadedBlocks {
    Candle { layers: Vec<Layer>, norm: LayerNorm },
    Cpu { blocks: Vec<CpuBlock>, norm: (Vec<f32>, Vec<f32>), scratch: Mutex<Scratch> },
}

/// A loaded DINOv2 backbone; `forward` gives transformers' `last_hidden_state`.
pub struct Dinov2 {
    pub config: Dinov2Config,
    /// The folder the weights came from (recorded in outputs).
    pub folder: PathBuf,
    patch: Conv2d,
    cls_token: Tensor,
    /// [1 + grid * grid, hidden] as trained.
    positions: Vec<f32>,
    blocks: LoadedBlocks,
    device: Device,
}

/// The names `--encoder` accepts for the hub's DINOv2 sizes.
pub const HUB_NAMES: [(&str, &str); 4] = [
    ("dinov2-small", "facebook/dinov2-small"),
    ("dinov2-base", "facebook/dinov2-base"),
    ("dinov2-large", "facebook/dinov2-large"),
    ("dinov2-giant", "facebook/dinov2-giant"),
];

/// The model folder for `--encoder NAME`: a short name (`dinov2-base`) or a hub id
/// (`facebook/dinov2-base`) is looked up in the Hugging Face cache (`$HF_HUB_CACHE`, else
/// `$HF_HOME/hub`, else `~/.cache/huggingface/hub`), newest snapshot first; anything else is
/// taken as a folder.
pub fn locate(name: &str) -> Result<PathBuf, String> {
    let as_folder = Path::new(name);
    if as_folder.join("config.json").is_file() {
        // Absolute, so that a saved progress model finds its encoder from any directory.
        return as_folder.canonicalize().map_err(|e| format!("{name}: {e}"));
    }
    let hub_id = HUB_NAMES.iter().find(|(short, id)| *short == name || *id == name).map(|(_, id)| *id);
    let Some(hub_id) = hub_id.or_else(|| name.contains('/').then_some(name)).filter(|_| !as_folder.exists()) else {
        return Err(format!(
            "{name}: no config.json in this folder (a DINOv2 model folder holds config.json and model.safetensors)"
        ));
    };
    let cache = std::env::var_os("HF_HUB_CACHE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HF_HOME").map(|h| PathBuf::from(h).join("hub")))
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/huggingface/hub")))
        .ok_or("cannot find the Hugging Face cache: set HF_HUB_CACHE")?;
    let snapshots = cache.join(format!("models--{}", hub_id.replace('/', "--"))).join("snapshots");
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(&snapshots)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.join("config.json").is_file() && p.join("model.safetensors").exists())
                .map(|p| (p.metadata().and_then(|m| m.modified()).unwrap_or(std::time::UNIX_EPOCH), p))
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found.pop().map(|(_, p)| p).ok_or_else(|| {
        format!(
            "{hub_id} is not in the Hugging Face cache ({} has no snapshot with config.json and model.safetensors); \
             download it with `huggingface-cli download {hub_id}` or pass the model folder",
            snapshots.display()
        )
    })
}

impl Dinov2 {
    /// Loads `folder/config.json` and `folder/model.safetensors` (float32, float16 or bfloat16
    /// weights, computed in float32), with the CPU path on the CPU and candle's elsewhere.
    pub fn load(folder: &Path, device: &Device) -> Result<Self, String> {
        let blocks = if device.is_cpu() { Blocks::Cpu } else { Blocks::Candle };
        Self::load_with(folder, device, blocks)
    }

    /// As `load`, with the block implementation chosen (the CPU path needs the CPU).
    pub fn load_with(folder: &Path, device: &Device, blocks: Blocks) -> Result<Self, String> {
        if blocks == Blocks::Cpu && !device.is_cpu() {
            return Err("the CPU implementation of the DINOv2 blocks needs --device cpu".into());
        }
        let config_path = folder.join("config.json");
        let text = std::fs::read_to_string(&config_path).map_err(|e| format!("{}: {e}", config_path.display()))?;
        let config: Dinov2Config =
            serde_json::from_str(&text).map_err(|e| format!("{}: not a DINOv2 config: {e}", config_path.display()))?;
        if config.use_swiglu_ffn {
            return Err(format!("{}: use_swiglu_ffn (DINOv2 giant) is not supported", config_path.display()));
        }
        if config.hidden_act != "gelu" {
            return Err(format!(
                "{}: hidden_act {:?} is not supported (DINOv2 uses gelu)",
                config_path.display(),
                config.hidden_act
            ));
        }
        if config.hidden_size % config.num_attention_heads != 0 {
            return Err(format!("{}: hidden_size is not a multiple of num_attention_heads", config_path.display()));
        }
        let weights = folder.join("model.safetensors");
        let device = device.clone();
        // SAFETY: the file is mapped read-only and not modified while the model lives (the
        // documented requirement of memory-mapped safetensors).
        let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[&weights], DType::F32, &device) }
            .map_err(|e| format!("{}: {e}", weights.display()))?;
        let build = || -> candle_core::Result<Self> {
            let h = config.hidden_size;
            let embeddings = vb.pp("embeddings");
            let conv = Conv2dConfig { stride: config.patch_size, ..Default::default() };
            let patch = conv2d(
                config.num_channels,
                h,
                config.patch_size,
                conv,
                embeddings.pp("patch_embeddings").pp("projection"),
            )?;
            let cls_token = embeddings.get((1, 1, h), "cls_token")?;
            let grid = config.image_size / config.patch_size;
            let positions =
                embeddings.get((1, grid * grid + 1, h), "position_embeddings")?.flatten_all()?.to_vec1::<f32>()?;
            let encoder = vb.pp("encoder").pp("layer");
            let loaded = match blocks {
                Blocks::Candle => LoadedBlocks::Candle {
                    layers: (0..config.num_hidden_layers)
                        .map(|i| Layer::new(&config, encoder.pp(i)))
                        .collect::<candle_core::Result<_>>()?,
                    norm: layer_norm(h, config.layer_norm_eps, vb.pp("layernorm"))?,
                },
                Blocks::Cpu => LoadedBlocks::Cpu {
                    blocks: (0..config.num_hidden_layers)
                        .map(|i| {
                            let weights = block_weights(&config, encoder.pp(i))?;
                            Ok(CpuBlock::new(weights, h, config.num_attention_heads, config.layer_norm_eps))
                        })
                        .collect::<candle_core::Result<_>>()?,
                    norm: norm_weights(h, vb.pp("layernorm"))?,
                    scratch: Mutex::new(Scratch::default()),
                },
            };
            Ok(Self {
                config: config.clone(),
                folder: folder.to_path_buf(),
                patch,
                cls_token,
                positions,
                blocks: loaded,
                device: device.clone(),
            })
        };
        build().map_err(|e| format!("{}: {e}", weights.display()))
    }

    /// Position embeddings for a grid of gh x gw patches, [1, 1 + gh * gw, hidden], as
    /// transformers' `interpolate_pos_encoding`: the trained ones when the patch count and a
    /// square input agree, else the patch part resized by torch's bicubic rule.
    fn position_embeddings(&self, gh: usize, gw: usize, square: bool) -> candle_core::Result<Tensor> {
        let h = self.config.hidden_size;
        let grid = self.config.image_size / self.config.patch_size;
        if gh * gw == grid * grid && square {
            return Tensor::from_slice(&self.positions, (1, grid * grid + 1, h), &self.device);
        }
        let mut out = self.positions[..h].to_vec();
        out.extend(bicubic_resize(&self.positions[h..], grid, grid, h, gh, gw));
        Tensor::from_vec(out, (1, gh * gw + 1, h), &self.device)
    }

    /// `pixels` [batch, channels, height, width], normalised as the model expects;
    /// returns `last_hidden_state` [batch, 1 + patches, hidden].
    pub fn forward(&self, pixels: &Tensor) -> candle_core::Result<Tensor> {
        let (b, _, height, width) = pixels.dims4()?;
        let patches = self.patch.forward(pixels)?; // [B, hidden, gh, gw]
        let (gh, gw) = (patches.dim(2)?, patches.dim(3)?);
        let patches = patches.flatten_from(2)?.transpose(1, 2)?; // [B, P, hidden]
        let cls = self.cls_token.broadcast_as((b, 1, self.config.hidden_size))?;
        let x =
            Tensor::cat(&[&cls, &patches], 1)?.broadcast_add(&self.position_embeddings(gh, gw, height == width)?)?;
        let (n, h) = (x.dim(1)?, self.config.hidden_size);
        match &self.blocks {
            LoadedBlocks::Candle { layers, norm } => {
                let mut x = x.reshape((b * n, h))?;
                for layer in layers {
                    x = layer.forward(&x, b, n)?;
                }
                norm.forward(&x)?.reshape((b, n, h))
            }
            LoadedBlocks::Cpu { blocks, norm, scratch } => {
                let mut x = x.flatten_all()?.to_vec1::<f32>()?;
                // A poisoned lock only means an earlier forward panicked; the buffers are
                // overwritten before they are read, so they are still fine to use.
                let mut scratch = scratch.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
                for block in blocks {
                    block.forward(&mut x, b, n, &mut scratch);
                }
                let mut out = vec![0f32; x.len()];
                dinov2_cpu::layer_norm(&x, &mut out, norm, h, self.config.layer_norm_eps as f32);
                Tensor::from_vec(out, (b, n, h), &self.device)
            }
        }
    }

    pub fn device(&self) -> &Device {
        &self.device
    }
}

/// torch's `interpolate(mode="bicubic", align_corners=False)` of an in_h x in_w grid of
/// `dim`-vectors (row-major, channels last) to out_h x out_w: Keys' cubic kernel with
/// a = -0.75, source coordinate (dst + 0.5) * in / out - 0.5, border samples clamped.
pub fn bicubic_resize(grid: &[f32], in_h: usize, in_w: usize, dim: usize, out_h: usize, out_w: usize) -> Vec<f32> {
    fn taps(out: usize, input: usize) -> Vec<([usize; 4], [f32; 4])> {
        const A: f32 = -0.75;
        let near = |x: f32| ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
        let far = |x: f32| ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A;
        let scale = input as f32 / out as f32;
        (0..out)
            .map(|o| {
                let src = scale * (o as f32 + 0.5) - 0.5;
                let base = src.floor();
                let t = src - base;
                let at = |k: i64| (base as i64 + k).clamp(0, input as i64 - 1) as usize;
                ([at(-1), at(0), at(1), at(2)], [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)])
            })
            .collect()
    }
    let (rows, cols) = (taps(out_h, in_h), taps(out_w, in_w));
    let mut out = vec![0f32; out_h * out_w * dim];
    for (oy, (ys, wy)) in rows.iter().enumerate() {
        for (ox, (xs, wx)) in cols.iter().enumerate() {
            let cell = &mut out[(oy * out_w + ox) * dim..][..dim];
            for c in 0..dim {
                // Along x for each of the four rows, then along y, as torch does.
                let mut value = 0f32;
                for (y, w_y) in ys.iter().zip(wy) {
                    let row = &grid[y * in_w * dim..];
                    let across: f32 = xs.iter().zip(wx).map(|(x, w_x)| row[x * dim + c] * w_x).sum();
                    value += across * w_y;
                }
                cell[c] = value;
            }
        }
    }
    out
}

/// ImageNet statistics: DINOv2's image processor normalises with them.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// size x size x 3 uint8 frames to the model's input [batch, 3, size, size]: /255, then
/// ImageNet mean / std.
pub fn pixel_values(frames: &[&[u8]], size: usize) -> Vec<f32> {
    let plane = size * size;
    let mut out = vec![0f32; frames.len() * 3 * plane];
    for (b, frame) in frames.iter().enumerate() {
        for (i, px) in frame.chunks_exact(3).take(plane).enumerate() {
            for c in 0..3 {
                out[(b * 3 + c) * plane + i] = (px[c] as f32 / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
            }
        }
    }
    out
}

/// What the progress predictor keeps of a frame's tokens: CLS, then the patch grid
/// average-pooled to pool x pool cells (fewer tokens keep a dataset's features in memory and
/// the predictor fast on a CPU), flattened: (1 + pool * pool) * hidden values.
pub fn pooled_tokens(hidden_state: &Tensor, pool: usize) -> candle_core::Result<Vec<Vec<f32>>> {
    let (b, n, h) = hidden_state.dims3()?;
    let grid = ((n - 1) as f64).sqrt().round() as usize;
    let cls = hidden_state.narrow(1, 0, 1)?;
    let patches = hidden_state.narrow(1, 1, n - 1)?.transpose(1, 2)?.reshape((b, h, grid, grid))?;
    let pooled = if pool == grid {
        patches
    } else {
        // Adaptive average pooling: cell i covers [floor(i * g / p), ceil((i + 1) * g / p)).
        let cell = |i: usize| (i * grid / pool, ((i + 1) * grid).div_ceil(pool));
        let mut rows = Vec::with_capacity(pool);
        for i in 0..pool {
            let (y0, y1) = cell(i);
            let mut cols = Vec::with_capacity(pool);
            for j in 0..pool {
                let (x0, x1) = cell(j);
                cols.push(patches.narrow(2, y0, y1 - y0)?.narrow(3, x0, x1 - x0)?.mean_keepdim(2)?.mean_keepdim(3)?);
            }
            rows.push(Tensor::cat(&cols, 3)?);
        }
        Tensor::cat(&rows, 2)?
    };
    let pooled = pooled.flatten_from(2)?.transpose(1, 2)?; // [B, pool^2, h]
    let tokens = Tensor::cat(&[&cls, &pooled], 1)?.flatten_from(1)?;
    tokens.to_vec2::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/dinov2_tiny")
    }

    /// The candle network against transformers 4.57.3 on the same random weights and inputs
    /// (testdata/generate_dinov2_tiny.py): at the trained 4 x 4 grid, interpolated up to 6 x 6
    /// and down to 3 x 3.
    #[test]
    fn last_hidden_state_matches_transformers() {
        let model = Dinov2::load(&fixture(), &Device::Cpu).unwrap();
        let expected = candle_core::safetensors::load(fixture().join("expected.safetensors"), &Device::Cpu).unwrap();
        let mut checked = 0;
        for case in ["trained_grid_56", "interpolated_84", "downsampled_42"] {
            let pixels = &expected[&format!("{case}.pixel_values")];
            let want = expected[&format!("{case}.last_hidden_state")].flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let got = model.forward(pixels).unwrap();
            assert_eq!(got.dims(), expected[&format!("{case}.last_hidden_state")].dims(), "{case}");
            let got = got.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
            let scale = want.iter().map(|v| v.abs()).fold(0f32, f32::max);
            assert!(worst < 1e-4 * scale.max(1.0), "{case}: largest difference {worst} (values up to {scale})");
            checked += want.len();
        }
        assert_eq!(checked, (2 * 37 + 17 + 10) * 32);
    }

    /// The CPU path (folded scales, fused query/key/value, strided heads, polynomial erf)
    /// against candle's ops on the same weights and a batch of several frames.
    #[test]
    fn cpu_blocks_match_candle_blocks() {
        let cpu = Dinov2::load(&fixture(), &Device::Cpu).unwrap();
        assert!(matches!(cpu.blocks, LoadedBlocks::Cpu { .. }));
        let candle = Dinov2::load_with(&fixture(), &Device::Cpu, Blocks::Candle).unwrap();
        let pixels = Tensor::randn(0f32, 1.0, (5, 3, 84, 84), &Device::Cpu).unwrap();
        let a = cpu.forward(&pixels).unwrap();
        let b = candle.forward(&pixels).unwrap();
        assert_eq!(a.dims(), &[5, 37, 32]);
        assert_eq!(a.dims(), b.dims());
        let (a, b) =
            (a.flatten_all().unwrap().to_vec1::<f32>().unwrap(), b.flatten_all().unwrap().to_vec1::<f32>().unwrap());
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-4, "largest difference {worst}");
        // A second call reuses the scratch buffers and gives the same tokens.
        let again = cpu.forward(&pixels).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(again, a);
    }

    #[test]
    fn bicubic_keeps_constants_and_the_trained_grid() {
        let grid: Vec<f32> = vec![2.5; 4 * 4 * 2];
        // Keys' weights sum to 1 (in float32 arithmetic, to a few ulps).
        for v in bicubic_resize(&grid, 4, 4, 2, 7, 3) {
            assert!((v - 2.5).abs() < 1e-5, "{v}");
        }
        // Same size: the source coordinates are the pixel centres, t = 0, the weights (0, 1, 0, 0).
        let ramp: Vec<f32> = (0..9).map(|v| v as f32).collect();
        assert_eq!(bicubic_resize(&ramp, 3, 3, 1, 3, 3), ramp);
    }

    #[test]
    fn pooling_averages_patch_cells_after_cls() {
        // batch 1, CLS + a 4 x 4 grid of 1-dim tokens valued by their index.
        let values: Vec<f32> = (0..17).map(|v| v as f32).collect();
        let t = Tensor::from_vec(values, (1, 17, 1), &Device::Cpu).unwrap();
        let pooled = pooled_tokens(&t, 2).unwrap();
        // Cells: patches 1,2,5,6 -> mean 3.5; 3,4,7,8 -> 5.5; 9,10,13,14 -> 11.5; 11,12,15,16 -> 13.5.
        assert_eq!(pooled, vec![vec![0.0, 3.5, 5.5, 11.5, 13.5]]);
    }

    #[test]
    fn a_folder_without_config_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let err = locate(dir.path().to_str().unwrap()).unwrap_err();
        assert!(err.contains("no config.json"), "{err}");
        std::env::set_var("HF_HUB_CACHE", dir.path());
        let err = locate("dinov2-small").unwrap_err();
        assert!(err.contains("facebook/dinov2-small is not in the Hugging Face cache"), "{err}");
        let snapshot = dir.path().join("models--facebook--dinov2-small/snapshots/abc");
        std::fs::create_dir_all(&snapshot).unwrap();
        std::fs::copy(fixture().join("config.json"), snapshot.join("config.json")).unwrap();
        std::fs::copy(fixture().join("model.safetensors"), snapshot.join("model.safetensors")).unwrap();
        assert_eq!(locate("facebook/dinov2-small").unwrap(), snapshot);
    }
}
