//! The progress predictor's network, after the reference `Discriminator` (scizor-method.md
//! §3.1): the tokens of two frames, each with a frame position embedding scaled by 0.5, and two
//! query tokens (CLS and an action bias); every block lets the queries attend over the image
//! tokens and themselves (post-LN: attention, residual, LayerNorm, GELU FFN, residual,
//! LayerNorm), the image tokens are not updated between blocks (as in the reference); a linear
//! head on CLS gives one logit per time bin.
//!
//! Deliberate differences from the reference: the frame encoder is a built-in learned patch
//! embedding, or frozen DINOv2 with its patch grid pooled to a few tokens (the reference keeps
//! every token) and projected to the model width, the model is small enough for a CPU, the
//! change between the two frames is part of the context (the paper's delta input; the
//! reference computes a difference and drops it): per token, the absolute difference of the
//! inputs, embedded and passed through a GELU MLP (see `ProgressConfig::delta_mlp`), and the
//! loss is a plain cross-entropy on logits (the reference applies it to softmaxed outputs).

use std::path::Path;

use candle_core::{DType, Device, Module, Tensor, D};
use candle_nn::{layer_norm, linear, Init, LayerNorm, Linear, VarBuilder, VarMap};

/// The model's shape and what it was trained on; saved as config.json beside the weights.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProgressConfig {
    /// Frames are resized to image_size x image_size.
    pub image_size: usize,
    pub patch: usize,
    pub d_model: usize,
    pub heads: usize,
    pub blocks: usize,
    pub ffn: usize,
    /// Time-bin edges in seconds; bins = edges - 1.
    pub bin_edges: Vec<f64>,
    pub encoder: String,
    /// Provenance of the weights.
    pub trained_on: String,
    pub camera: String,
    pub fps: f64,
    pub steps: usize,
    /// A frozen encoder in front of the predictor (DINOv2); None: the built-in patch embedding
    /// of `image_size` frames, learned with the predictor.
    #[serde(default)]
    pub frozen_encoder: Option<FrozenEncoder>,
    /// The change tokens embed |b - a| of each token's inputs and pass through a GELU MLP
    /// (d -> ffn -> d), with a residual. Without it a change token is linear in b - a, and
    /// attention's weighted average of changes that cancel (an arm leaving one patch and
    /// entering the next) cannot tell how far it moved: on the defect benchmark such a model
    /// stayed at chance (loss 1.56-1.60, ln 5 = 1.61), with it the loss fell to 1.17. False for
    /// models saved before it existed.
    #[serde(default)]
    pub delta_mlp: bool,
    /// The robot state beside the frames (see `state`): one token per frame and one for the
    /// change between them. None: the frames alone, as the reference.
    #[serde(default)]
    pub state: Option<super::state::StateInput>,
}

/// Which frozen encoder made the predictor's input tokens, so that a saved model scores other
/// datasets on the same features.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrozenEncoder {
    /// The model folder the weights were read from at training time.
    pub folder: String,
    pub dinov2: super::dinov2::Dinov2Config,
    /// Frames are resized to this square before the encoder.
    pub image_size: usize,
    /// The patch grid is average-pooled to pool x pool tokens (after CLS).
    pub pool: usize,
}

impl ProgressConfig {
    pub fn small(bin_edges: Vec<f64>) -> Self {
        Self {
            // 64 px frames in 8 px patches (64 tokens): on the defect benchmark 32 px frames
            // gave pause recall 0.42-0.48, 64 px 0.64-0.75 (docs/benchmarks.md).
            image_size: 64,
            patch: 8,
            d_model: 64,
            heads: 2,
            blocks: 2,
            ffn: 128,
            bin_edges,
            encoder: "built-in patch embedding (learned with the predictor)".into(),
            trained_on: String::new(),
            camera: String::new(),
            fps: 0.0,
            steps: 0,
            frozen_encoder: None,
            delta_mlp: true,
            state: None,
        }
    }

    pub fn bins(&self) -> usize {
        self.bin_edges.len() - 1
    }

    /// Input tokens per frame: patches of the built-in embedding, or CLS plus the pooled grid.
    pub fn tokens(&self) -> usize {
        match &self.frozen_encoder {
            Some(e) => 1 + e.pool * e.pool,
            None => (self.image_size / self.patch).pow(2),
        }
    }

    /// Values per input token: a patch's pixels, or the encoder's hidden size.
    pub fn token_dim(&self) -> usize {
        match &self.frozen_encoder {
            Some(e) => e.dinov2.hidden_size,
            None => self.patch * self.patch * 3,
        }
    }

    /// Values per frame of the model's input: its image tokens, then its state.
    pub fn frame_width(&self) -> usize {
        self.tokens() * self.token_dim() + self.state_dims()
    }

    pub fn state_dims(&self) -> usize {
        self.state.as_ref().map_or(0, |s| s.dims())
    }
}

/// ImageNet statistics, as the reference normalises frames.
const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// One frame (image_size x image_size x 3 bytes) as normalised patch rows, appended to `out`:
/// [patches, patch * patch * 3].
pub fn patchify_into(frame: &[u8], cfg: &ProgressConfig, out: &mut Vec<f32>) {
    let (s, p) = (cfg.image_size, cfg.patch);
    let per_side = s / p;
    for py in 0..per_side {
        for px in 0..per_side {
            for y in 0..p {
                for x in 0..p {
                    let at = ((py * p + y) * s + px * p + x) * 3;
                    for c in 0..3 {
                        out.push((frame[at + c] as f32 / 255.0 - MEAN[c]) / STD[c]);
                    }
                }
            }
        }
    }
}

struct Block {
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
    ln1: LayerNorm,
    ff1: Linear,
    ff2: Linear,
    ln2: LayerNorm,
    heads: usize,
}

impl Block {
    fn new(cfg: &ProgressConfig, vb: VarBuilder) -> candle_core::Result<Self> {
        let d = cfg.d_model;
        Ok(Self {
            q: linear(d, d, vb.pp("q"))?,
            k: linear(d, d, vb.pp("k"))?,
            v: linear(d, d, vb.pp("v"))?,
            o: linear(d, d, vb.pp("o"))?,
            ln1: layer_norm(d, 1e-5, vb.pp("ln1"))?,
            ff1: linear(d, cfg.ffn, vb.pp("ff1"))?,
            ff2: linear(cfg.ffn, d, vb.pp("ff2"))?,
            ln2: layer_norm(d, 1e-5, vb.pp("ln2"))?,
            heads: cfg.heads,
        })
    }

    /// Queries [B, Q, d] attend over `context` [B, M, d].
    fn forward(&self, queries: &Tensor, context: &Tensor) -> candle_core::Result<Tensor> {
        let (b, nq, d) = queries.dims3()?;
        let m = context.dim(1)?;
        let dh = d / self.heads;
        let split = |x: Tensor, n: usize| x.reshape((b, n, self.heads, dh))?.transpose(1, 2)?.contiguous();
        let q = split(self.q.forward(queries)?, nq)?;
        let k = split(self.k.forward(context)?, m)?;
        let v = split(self.v.forward(context)?, m)?;
        let scores = (q.matmul(&k.transpose(2, 3)?.contiguous()?)? / (dh as f64).sqrt())?;
        let attended = candle_nn::ops::softmax_last_dim(&scores)?.matmul(&v)?;
        let attended = attended.transpose(1, 2)?.contiguous()?.reshape((b, nq, d))?;
        let x = self.ln1.forward(&(queries + self.o.forward(&attended)?)?)?;
        let y = self.ff2.forward(&self.ff1.forward(&x)?.gelu_erf()?)?;
        self.ln2.forward(&(x + y)?)
    }
}

/// The state's embedding, and the change's: [b - a, |b - a|] embedded, then a GELU MLP with a
/// residual, as the image change tokens.
struct StateLayers {
    embed: Linear,
    change: Linear,
    up: Linear,
    down: Linear,
}

pub struct ProgressModel {
    pub config: ProgressConfig,
    pub vars: VarMap,
    patch_embed: Linear,
    delta_mlp: Option<(Linear, Linear, Linear)>,
    state_layers: Option<StateLayers>,
    patch_pos: Tensor,
    frame_pos: Tensor,
    queries: Tensor,
    blocks: Vec<Block>,
    head: Linear,
    device: Device,
}

impl ProgressModel {
    /// A freshly initialised model, its weights drawn from `seed` (candle's CPU generator
    /// cannot be seeded, and a model must be reproducible).
    pub fn seeded(config: ProgressConfig, seed: u64, device: &Device) -> candle_core::Result<Self> {
        let model = Self::new(config, device)?;
        let mut rng = crate::curation::dedup::SplitMix64::new(seed ^ 0x0005_EED5_0F5E_ED00);
        let vars = model.vars.data().lock().unwrap_or_else(|e| e.into_inner());
        let mut names: Vec<&String> = vars.keys().collect();
        names.sort();
        for name in names {
            let var = &vars[name];
            let dims = var.dims().to_vec();
            let count: usize = dims.iter().product();
            let std = match (name.rsplit('.').next(), dims.len()) {
                // Linear weights [out, in]: normal with std 1/sqrt(fan_in).
                (Some("weight"), 2) => 1.0 / (dims[1] as f64).sqrt(),
                // LayerNorm scales: ones, as candle made them.
                (Some("weight"), _) => continue,
                // LayerNorm shifts and linear biases: zeros. candle's `linear` draws its bias
                // from its own unseeded generator, which made every training run differ.
                (Some("bias"), _) => {
                    var.set(&Tensor::zeros(dims, DType::F32, &model.device)?)?;
                    continue;
                }
                // Position embeddings and query tokens.
                _ => 0.02,
            };
            let values: Vec<f32> = (0..count)
                .map(|_| {
                    let (u1, u2) = (rng.next_f64().max(f64::MIN_POSITIVE), rng.next_f64());
                    ((-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos() * std) as f32
                })
                .collect();
            var.set(&Tensor::from_vec(values, dims, &model.device)?)?;
        }
        drop(vars);
        Ok(model)
    }

    /// A model with candle's default initialisation (used before loading weights).
    pub fn new(config: ProgressConfig, device: &Device) -> candle_core::Result<Self> {
        let vars = VarMap::new();
        let device = device.clone();
        let vb = VarBuilder::from_varmap(&vars, DType::F32, &device);
        let d = config.d_model;
        let small = Init::Randn { mean: 0.0, stdev: 0.02 };
        let patch_embed = linear(config.token_dim(), d, vb.pp("patch_embed"))?;
        let delta_mlp = if config.delta_mlp {
            Some((
                linear(config.token_dim(), d, vb.pp("delta_embed"))?,
                linear(d, config.ffn, vb.pp("delta_mlp1"))?,
                linear(config.ffn, d, vb.pp("delta_mlp2"))?,
            ))
        } else {
            None
        };
        let state_layers = match config.state_dims() {
            0 => None,
            dims => Some(StateLayers {
                embed: linear(dims, d, vb.pp("state_embed"))?,
                change: linear(2 * dims, d, vb.pp("state_change"))?,
                up: linear(d, config.ffn, vb.pp("state_mlp1"))?,
                down: linear(config.ffn, d, vb.pp("state_mlp2"))?,
            }),
        };
        let patch_pos = vb.get_with_hints((config.tokens(), d), "patch_pos", small)?;
        let frame_pos = vb.get_with_hints((2, d), "frame_pos", small)?;
        let queries = vb.get_with_hints((2, d), "queries", small)?;
        let blocks = (0..config.blocks)
            .map(|i| Block::new(&config, vb.pp(format!("block{i}"))))
            .collect::<candle_core::Result<_>>()?;
        let head = linear(d, config.bins(), vb.pp("head"))?;
        Ok(Self {
            config,
            vars,
            patch_embed,
            delta_mlp,
            state_layers,
            patch_pos,
            frame_pos,
            queries,
            blocks,
            head,
            device,
        })
    }

    /// Loads `dir/model.safetensors` with `dir/config.json`.
    pub fn load(dir: &Path, device: &Device) -> Result<Self, String> {
        let config_path = dir.join("config.json");
        let text = std::fs::read_to_string(&config_path).map_err(|e| format!("{}: {e}", config_path.display()))?;
        let config: ProgressConfig =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", config_path.display()))?;
        let mut model = Self::new(config, device).map_err(|e| e.to_string())?;
        let weights = dir.join("model.safetensors");
        model.vars.load(&weights).map_err(|e| format!("{}: {e}", weights.display()))?;
        Ok(model)
    }

    /// Writes `dir/model.safetensors` and `dir/config.json`.
    pub fn save(&self, dir: &Path) -> Result<(), String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        self.vars.save(dir.join("model.safetensors")).map_err(|e| e.to_string())?;
        let text = serde_json::to_string_pretty(&self.config).map_err(|e| e.to_string())?;
        std::fs::write(dir.join("config.json"), text).map_err(|e| format!("{}: {e}", dir.display()))
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    fn tokens(&self, patches: &Tensor, frame: usize) -> candle_core::Result<Tensor> {
        let position = (self.patch_pos.broadcast_add(&(self.frame_pos.narrow(0, frame, 1)? * 0.5)?))?;
        self.patch_embed.forward(patches)?.broadcast_add(&position)
    }

    /// Logits [B, bins] for frame pairs given as input tokens: patch rows (see `patchify_into`) or
    /// the frozen encoder's pooled tokens, each frame's followed by its normalised state when
    /// the model has one (`ProgressConfig::frame_width` values a frame).
    pub fn logits(&self, current: &[f32], goal: &[f32], batch: usize) -> candle_core::Result<Tensor> {
        let (tokens, width, image) =
            (self.config.tokens(), self.config.token_dim(), self.config.tokens() * self.config.token_dim());
        let rows = |values: &[f32]| Tensor::from_slice(values, (batch, self.config.frame_width()), &self.device);
        let (a_all, b_all) = (rows(current)?, rows(goal)?);
        let a = a_all.narrow(1, 0, image)?.reshape((batch, tokens, width))?;
        let b = b_all.narrow(1, 0, image)?.reshape((batch, tokens, width))?;
        let (ta, tb) = (self.tokens(&a, 0)?, self.tokens(&b, 1)?);
        // The change between the frames as tokens of its own, as the paper describes (the
        // reference computes a difference and then drops it): |b - a| per token, so that motion
        // in opposite directions does not cancel, then a GELU MLP.
        let delta = match &self.delta_mlp {
            Some((embed, up, down)) => {
                let change = embed.forward(&(&b - &a)?.abs()?)?;
                (&change + down.forward(&up.forward(&change)?.gelu_erf()?)?)?
            }
            None => (self.patch_embed.forward(&b)? - self.patch_embed.forward(&a)?)?,
        };
        let delta = delta.broadcast_add(&self.patch_pos)?;
        let mut context = vec![ta, tb, delta];
        let mut state_change = None;
        if let Some(layers) = &self.state_layers {
            let dims = self.config.state_dims();
            let (sa, sb) = (a_all.narrow(1, image, dims)?, b_all.narrow(1, image, dims)?);
            let moved = (&sb - &sa)?;
            let change = layers.change.forward(&Tensor::cat(&[&moved, &moved.abs()?], 1)?)?;
            let change = (&change + layers.down.forward(&layers.up.forward(&change)?.gelu_erf()?)?)?;
            let frame = |s: &Tensor, at: usize| {
                layers.embed.forward(s)?.broadcast_add(&(self.frame_pos.narrow(0, at, 1)? * 0.5)?)
            };
            context.push(Tensor::stack(&[frame(&sa, 0)?, frame(&sb, 1)?, change.clone()], 1)?);
            state_change = Some(change);
        }
        let image = Tensor::cat(&context, 1)?;
        let mut queries = self.queries.unsqueeze(0)?.broadcast_as((batch, 2, self.config.d_model))?.contiguous()?;
        if let Some(change) = state_change {
            queries = queries.broadcast_add(&change.unsqueeze(1)?)?;
        }
        for block in &self.blocks {
            // Every block sees the original image tokens; only the queries are carried on.
            let context = Tensor::cat(&[&image, &queries], 1)?;
            queries = block.forward(&queries, &context)?;
        }
        self.head.forward(&queries.narrow(1, 0, 1)?.squeeze(1)?)
    }

    /// Bin probabilities for frame pairs.
    pub fn probabilities(&self, current: &[f32], goal: &[f32], batch: usize) -> candle_core::Result<Vec<Vec<f32>>> {
        candle_nn::ops::softmax(&self.logits(current, goal, batch)?, D::Minus1)?.to_vec2()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every weight, bias and norm of a model, by name.
    fn weights(model: &ProgressModel) -> Vec<(String, Vec<f32>)> {
        let vars = model.vars.data().lock().unwrap();
        let mut out: Vec<(String, Vec<f32>)> = vars
            .iter()
            .map(|(name, var)| (name.clone(), var.flatten_all().unwrap().to_vec1::<f32>().unwrap()))
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    #[test]
    fn a_seeded_model_is_the_same_model_every_time() {
        let config = ProgressConfig::small(vec![0.0, 0.5, 1.0, 2.0, 5.0, 10000.0]);
        let a = ProgressModel::seeded(config.clone(), 7, &Device::Cpu).unwrap();
        let b = ProgressModel::seeded(config.clone(), 7, &Device::Cpu).unwrap();
        let (wa, wb) = (weights(&a), weights(&b));
        assert!(wa.iter().any(|(name, _)| name.ends_with(".bias")));
        assert_eq!(wa, wb);
        let c = ProgressModel::seeded(config, 8, &Device::Cpu).unwrap();
        assert_ne!(wa, weights(&c));
    }
}
