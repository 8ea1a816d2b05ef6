//! Writing robomimic files from segments of a robomimic source.
//!
//! Cost follows what changes: a demo kept whole is copied with H5Ocopy (its chunks move as
//! stored, compressed bytes are never decoded); a cut demo gets its per-step datasets sliced
//! with the source's datatype, chunking and filters, its per-episode data copied, and its
//! per-chunk SCIZOR rows dropped (they describe frames that no longer line up).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use hdf5::{File, Group};
use scizor_episode::segment::SegmentScores;
use scizor_episode::{DriverError, FeatureEdit, Segment, Sink, SinkOptions, SinkReport, Source};

use crate::chunks::ChunkWriter;
use crate::h5;
use crate::layout::{h5_error, Role, PROVENANCE_ATTRS, REMOVAL_REASON, SAMPLE_MASK};
use crate::source::{read_masks, RobomimicSource};

pub struct RobomimicSink {
    path: PathBuf,
    file: File,
    data: Group,
    options: SinkOptions,
    /// (output demo, input number, source demo) in output order.
    outputs: Vec<(String, usize, String)>,
    /// Under `split`: each written demo and whether it is in the validation split.
    validation_outputs: Vec<(String, bool)>,
    total: i64,
    copied_whole: usize,
    /// Each input's filter keys (several inputs in a merge).
    source_masks: Vec<Vec<(String, Vec<String>)>>,
    source_file: File,
    source_had_total: bool,
    source_had_num_demos: bool,
    /// Writes the chunks the direct copy engine produces, in the background.
    writer: Option<ChunkWriter>,
}

fn native<'a>(path: &Path, source: &'a dyn Source) -> Result<&'a RobomimicSource, DriverError> {
    source.as_any().downcast_ref::<RobomimicSource>().ok_or_else(|| {
        DriverError::new(
            path,
            format!("writing robomimic HDF5 from a {} dataset is not supported yet", source.info().format),
        )
    })
}

impl RobomimicSink {
    pub fn create(path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Self, DriverError> {
        let src = native(path, source)?;
        let fail = |what: &str, e: &dyn std::fmt::Display| h5_error(path, what, e);
        // A copy reads the input as much as it writes the output, and fails on a damaged input
        // far more often: its errors name both.
        let from = src.path.display().to_string();
        let copy_fail = |what: &str, e: &dyn std::fmt::Display| h5_error(path, &format!("{what} from {from}"), e);
        let file = File::create(path).map_err(|e| fail("cannot create the output", &e))?;
        h5::copy_attributes(&src.file, &file, &[]).map_err(|e| copy_fail("copying file attributes", &e))?;
        for name in src.file.member_names().map_err(|e| fail("listing the source root", &e))? {
            if name != "data" && name != "mask" {
                src.file
                    .group("/")
                    .and_then(|root| root.loc_type_by_name(&name).map(|_| root))
                    .and_then(|root| copy_member(&root, &name, &file))
                    .map_err(|e| copy_fail(&format!("copying /{name}"), &e))?;
            }
        }
        let src_data = src.file.group("data").map_err(|e| h5_error(&src.path, "opening /data", e))?;
        let data = file.create_group("data").map_err(|e| fail("creating /data", &e))?;
        h5::copy_attributes(&src_data, &data, &[]).map_err(|e| copy_fail("copying /data attributes", &e))?;
        for name in &src.data_extras {
            copy_member(&src_data, name, &data).map_err(|e| copy_fail(&format!("copying /data/{name}"), &e))?;
        }
        let attrs = src_data.attr_names().unwrap_or_default();
        Ok(Self {
            path: path.to_path_buf(),
            file,
            data,
            options: options.clone(),
            outputs: Vec::new(),
            validation_outputs: Vec::new(),
            total: 0,
            copied_whole: 0,
            source_masks: vec![read_masks(&src.path, &src.file)?],
            source_file: src.file.clone(),
            source_had_total: attrs.iter().any(|a| a == "total"),
            source_had_num_demos: attrs.iter().any(|a| a == "num_demos"),
            writer: Some(ChunkWriter::new()),
        })
    }

    fn error(&self, demo: &str, what: &str, e: impl std::fmt::Display) -> DriverError {
        h5_error(&self.path, what, e).episode(demo.to_string())
    }

    /// Writes the cut segments of one source demo as new demos. Each per-step dataset is
    /// copied for all segments in one pass, so a stored chunk shared by several segments is
    /// read and decoded once.
    fn write_cuts(&self, src: &RobomimicSource, segments: &[(&Segment, Group, String)]) -> Result<(), DriverError> {
        let Some((first, _, _)) = segments.first() else { return Ok(()) };
        let (src_demo, src_group) = src.demo_group(first.source_index)?;
        let (members, groups) = src.members(first.source_index)?;
        let from = src.path.display();
        for (_, out, name) in segments {
            h5::copy_attributes(&src_group, out, PROVENANCE_ATTRS)
                .map_err(|e| self.error(name, &format!("copying demo attributes from {from}"), e))?;
            for path in &groups {
                let g = out.create_group(path).map_err(|e| self.error(name, &format!("creating group {path}"), e))?;
                let sg = src_group.group(path).map_err(|e| {
                    h5_error(&src.path, &format!("opening group {path}"), e).episode(src_demo.name.clone())
                })?;
                h5::copy_attributes(&sg, &g, &[])
                    .map_err(|e| self.error(name, &format!("copying attributes of {path} from {from}"), e))?;
            }
        }
        for m in &members {
            if m.path == SAMPLE_MASK || m.path == REMOVAL_REASON || m.role == Role::PerChunk {
                continue;
            }
            let Some(target) = self.edited_path(&m.path) else { continue };
            let (parent_path, leaf) = target.rsplit_once('/').unwrap_or(("", target.as_str()));
            let located = |e: &dyn std::fmt::Display| {
                DriverError::new(&src.path, e.to_string()).episode(src_demo.name.clone()).key(m.path.clone())
            };
            let mut targets = Vec::with_capacity(segments.len());
            for (segment, out, name) in segments {
                let parent = if parent_path.is_empty() {
                    out.clone()
                } else {
                    out.group(parent_path).map_err(|e| self.error(name, "opening output group", e))?
                };
                match m.role {
                    Role::PerStep => {
                        targets.push((hdf5::Location::clone(&parent), leaf.to_string(), segment.start, segment.end))
                    }
                    _ => m.dataset.copy_to(&parent, leaf).map_err(|e| located(&e))?,
                }
            }
            if !targets.is_empty() {
                let writer = self.writer.as_ref().expect("the writer lives until finish");
                crate::rows::copy_row_ranges(&m.dataset, &targets, writer).map_err(|e| located(&e))?;
            }
        }
        for (segment, out, name) in segments {
            h5::write_int_attr(out, "num_samples", segment.len() as i64)
                .map_err(|e| self.error(name, "writing num_samples", e))?;
        }
        Ok(())
    }

    /// Where a demo member goes under `--drop-feature` / `--rename-feature` (None: left out).
    /// An edit of `obs/x` applies to `next_obs/x` too, so the pair stays a pair.
    fn edited_path(&self, path: &str) -> Option<String> {
        let edits = &self.options.feature_edits;
        if let Some(leaf) = path.strip_prefix("next_obs/") {
            let obs = format!("obs/{leaf}");
            if edits.of(path) == FeatureEdit::Keep && edits.of(&obs) != FeatureEdit::Keep {
                let new = edits.output_name(&obs, &obs)?;
                return Some(format!("next_obs/{}", new.trim_start_matches("obs/")));
            }
        }
        edits.output_name(path, path)
    }

    /// A whole demo member by member (each dataset by H5Ocopy, as stored), with the edits:
    /// dropped datasets are never copied, so the file holds no freed space.
    fn copy_demo_edited(&self, from: &Group, name: &str) -> Result<(), String> {
        let out = self.data.create_group(name).map_err(|e| e.to_string())?;
        h5::copy_attributes(from, &out, &[]).map_err(|e| e.to_string())?;
        self.copy_members_edited(from, &out, "")
    }

    fn copy_members_edited(&self, from: &Group, to: &Group, prefix: &str) -> Result<(), String> {
        for member in from.member_names().map_err(|e| e.to_string())? {
            let path = if prefix.is_empty() { member.clone() } else { format!("{prefix}/{member}") };
            if let Ok(group) = from.group(&member) {
                let sub = to.create_group(&member).map_err(|e| format!("{path}: {e}"))?;
                h5::copy_attributes(&group, &sub, &[]).map_err(|e| format!("{path}: {e}"))?;
                self.copy_members_edited(&group, &sub, &path)?;
            } else if let Some(target) = self.edited_path(&path) {
                let leaf = target.rsplit('/').next().unwrap_or(&target);
                let dataset = from.dataset(&member).map_err(|e| format!("{path}: {e}"))?;
                dataset.copy_to(to, leaf).map_err(|e| format!("{path}: {e}"))?;
            }
        }
        Ok(())
    }

    /// The SCIZOR reference layout the robomimic fork's trainer reads: per-step
    /// `subop_score` (unmixed) and per-chunk `max_sim` with its `[start, end)` rows.
    fn write_reference_scores(path: &Path, out: &Group, name: &str, scores: &SegmentScores) -> Result<(), DriverError> {
        let err = |what: &str, e: &dyn std::fmt::Display| h5_error(path, what, e).episode(name.to_string());
        let replace = |key: &str| -> Result<(), DriverError> {
            if out.link_exists(key) {
                out.unlink(key).map_err(|e| err(&format!("replacing {key}"), &e))?;
            }
            Ok(())
        };
        if let Some(subop) = &scores.subop {
            replace("subop_score")?;
            out.new_dataset::<f64>()
                .shape(subop.len())
                .create("subop_score")
                .and_then(|d| d.write_raw(subop))
                .map_err(|e| err("writing subop_score", &e))?;
        }
        if !scores.dedup_chunks.is_empty() {
            replace("max_sim")?;
            replace("max_sim_idx")?;
            let sims: Vec<f64> = scores.dedup_chunks.iter().map(|c| c.max_sim).collect();
            let rows: Vec<i64> = scores.dedup_chunks.iter().flat_map(|c| [c.start as i64, c.end as i64]).collect();
            out.new_dataset::<f64>()
                .shape(sims.len())
                .create("max_sim")
                .and_then(|d| d.write_raw(&sims))
                .map_err(|e| err("writing max_sim", &e))?;
            out.new_dataset::<i64>()
                .shape((sims.len(), 2))
                .create("max_sim_idx")
                .and_then(|d| d.write_raw(&rows))
                .map_err(|e| err("writing max_sim_idx", &e))?;
        }
        Ok(())
    }

    /// Provenance attributes, the sample mask and scores of one written demo; shared with the
    /// neutral writer (`neutral.rs`) so both paths record the same.
    pub(crate) fn annotate(
        path: &Path,
        options: &SinkOptions,
        out: &Group,
        name: &str,
        segment: &Segment,
    ) -> Result<(), DriverError> {
        let err = |what: &str, e: &dyn std::fmt::Display| h5_error(path, what, e).episode(name.to_string());
        if options.reference_scores {
            return match &segment.scores {
                Some(scores) => Self::write_reference_scores(path, out, name, scores),
                None => Ok(()),
            };
        }
        for stale in [SAMPLE_MASK, REMOVAL_REASON] {
            if out.link_exists(stale) {
                out.unlink(stale).map_err(|e| err("replacing an old scizor dataset", &e))?;
            }
        }
        if options.record_provenance {
            h5::write_string_attr(out, "scizor_source_demo", &segment.source_key).map_err(|e| err("provenance", &e))?;
            for (attr, value) in [("scizor_source_start", segment.start), ("scizor_source_end", segment.end)] {
                if out.attr(attr).is_ok() {
                    out.delete_attr(attr).map_err(|e| err("provenance", &e))?;
                }
                out.new_attr::<i64>()
                    .create(attr)
                    .and_then(|a| a.write_scalar(&(value as i64)))
                    .map_err(|e| err("provenance", &e))?;
            }
        }
        let mask = segment.sample_mask();
        out.new_dataset::<u8>()
            .shape(mask.len())
            .create(SAMPLE_MASK)
            .and_then(|d| d.write_raw(&mask))
            .map_err(|e| err("writing scizor_sample_mask", &e))?;
        if let Some(scores) = &segment.scores {
            out.new_dataset::<u8>()
                .shape(scores.removal_reason.len())
                .create(REMOVAL_REASON)
                .and_then(|d| d.write_raw(&scores.removal_reason))
                .map_err(|e| err("writing scizor_removal_reason", &e))?;
            if let (Some(subop), false) = (&scores.subop, out.link_exists("subop_score")) {
                out.new_dataset::<f64>()
                    .shape(subop.len())
                    .create("subop_score")
                    .and_then(|d| d.write_raw(subop))
                    .map_err(|e| err("writing subop_score", &e))?;
            }
        }
        Ok(())
    }

    fn write_masks(&self) -> Result<(), DriverError> {
        let err = |what: &str, e: &dyn std::fmt::Display| h5_error(&self.path, what, e).key("mask");
        let split = self.options.validation.is_some();
        if self.source_masks.iter().all(Vec::is_empty) && !split {
            return Ok(());
        }
        let mut by_source: HashMap<(usize, &str), Vec<&str>> = HashMap::new();
        for (out, input, src) in &self.outputs {
            by_source.entry((*input, src.as_str())).or_default().push(out.as_str());
        }
        // Copied as stored only when every demo a filter key names was written under its own
        // name; a selection or a shard leaves some out, and a filter key must not name them.
        let unchanged = self.source_masks.len() == 1
            && self.source_masks[0]
                .iter()
                .flat_map(|(_, demos)| demos)
                .all(|d| by_source.get(&(0, d.as_str())).is_some_and(|outs| outs.len() == 1 && outs[0] == d.as_str()));
        if self.options.keep_episode_keys && unchanged && !split {
            return self
                .source_file
                .group("/")
                .and_then(|root| root.loc_type_by_name("mask").map(|_| root))
                .and_then(|root| copy_member(&root, "mask", &self.file))
                .map_err(|e| err(&format!("copying /mask from {}", self.source_file.filename()), &e));
        }
        let src_mask = self.source_file.group("mask").ok();
        let mask = self.file.create_group("mask").map_err(|e| err("creating /mask", &e))?;
        if let Some(src_mask) = &src_mask {
            h5::copy_attributes(src_mask, &mask, &[]).map_err(|e| err("copying /mask attributes", &e))?;
        }
        // Every filter key any input has, in the order they first appear; each lists the
        // inputs' demos in input order.
        let mut keys: Vec<&str> = Vec::new();
        for masks in &self.source_masks {
            for (key, _) in masks {
                if !keys.contains(&key.as_str()) {
                    keys.push(key);
                }
            }
        }
        // `split`: robomimic's own train / valid filter keys, replacing the source's.
        const SPLIT_KEYS: [(&str, bool); 2] = [("train", false), ("valid", true)];
        if split {
            keys.retain(|k| !SPLIT_KEYS.iter().any(|(name, _)| name == k));
            for (key, validation) in SPLIT_KEYS {
                let names: Vec<String> =
                    self.validation_outputs.iter().filter(|(_, v)| *v == validation).map(|(n, _)| n.clone()).collect();
                h5::write_fixed_string_array(&mask, key, &names)
                    .map_err(|e| err(&format!("writing mask/{key}"), &e))?;
            }
        }
        for key in keys {
            let names: Vec<String> = self
                .source_masks
                .iter()
                .enumerate()
                .flat_map(|(input, masks)| {
                    masks
                        .iter()
                        .filter(|(k, _)| k == key)
                        .flat_map(move |(_, demos)| demos.iter().map(move |d| (input, d)))
                })
                .flat_map(|(input, d)| by_source.get(&(input, d.as_str())).cloned().unwrap_or_default())
                .map(str::to_string)
                .collect();
            h5::write_fixed_string_array(&mask, key, &names).map_err(|e| err(&format!("writing mask/{key}"), &e))?;
            if let Some(src_ds) = src_mask.as_ref().and_then(|m| m.dataset(key).ok()) {
                let out_ds = mask.dataset(key).map_err(|e| err("opening a filter key", &e))?;
                h5::copy_attributes(&src_ds, &out_ds, &[]).map_err(|e| err("copying filter key attributes", &e))?;
            }
        }
        Ok(())
    }
}

/// Copies one member (group or dataset) of `from` with H5Ocopy: stored bytes, every attribute.
fn copy_member(from: &Group, name: &str, to: &hdf5::Location) -> hdf5::Result<()> {
    match from.group(name) {
        Ok(g) => g.copy_to(to, name),
        Err(_) => from.dataset(name)?.copy_to(to, name),
    }
}

impl Sink for RobomimicSink {
    /// A further input of a merge: its filter keys join the others'.
    fn begin_source(&mut self, source: &dyn Source) -> Result<(), DriverError> {
        let src = native(&self.path, source)?;
        self.source_masks.push(read_masks(&src.path, &src.file)?);
        Ok(())
    }

    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        Ok(self.write_episode(source, std::slice::from_ref(segment))?.remove(0))
    }

    fn write_episode(&mut self, source: &dyn Source, segments: &[Segment]) -> Result<Vec<String>, DriverError> {
        let src = native(&self.path, source)?;
        let mut keys = Vec::with_capacity(segments.len());
        let mut written = Vec::with_capacity(segments.len());
        let mut cuts = Vec::new();
        for segment in segments {
            let name = if self.options.keep_episode_keys {
                segment.source_key.clone()
            } else {
                format!("demo_{}", self.outputs.len() + keys.len())
            };
            if segment.is_whole_episode() {
                let (_, src_group) = src.demo_group(segment.source_index)?;
                // H5Ocopy fails on what it reads far more often than on what it writes: a
                // damaged input is named, with its demo.
                let copied = if self.options.feature_edits.is_empty() {
                    src_group.copy_to(&self.data, &name).map_err(|e| e.to_string())
                } else {
                    self.copy_demo_edited(&src_group, &name)
                };
                copied.map_err(|e| {
                    let what = format!("copying {} from {}", segment.source_key, src.path.display());
                    self.error(&name, &what, e)
                })?;
                self.copied_whole += 1;
                let out = self.data.group(&name).map_err(|e| self.error(&name, "opening the copied demo", e))?;
                written.push((segment, out, name.clone()));
            } else {
                let out = self.data.create_group(&name).map_err(|e| self.error(&name, "creating the demo", e))?;
                cuts.push((segment, out.clone(), name.clone()));
                written.push((segment, out, name.clone()));
            }
            keys.push(name);
        }
        self.write_cuts(src, &cuts)?;
        for (segment, out, name) in &written {
            if self.options.record_provenance || segment.scores.is_some() {
                Self::annotate(&self.path, &self.options, out, name, segment)?;
            }
            self.total += segment.len() as i64;
            self.outputs.push((name.clone(), self.source_masks.len() - 1, segment.source_key.clone()));
            if let Some(validation) = &self.options.validation {
                self.validation_outputs
                    .push((name.clone(), validation.get(segment.source_index).copied().unwrap_or(false)));
            }
        }
        Ok(keys)
    }

    fn finish(mut self: Box<Self>) -> Result<SinkReport, DriverError> {
        let err = |what: &str, e: &dyn std::fmt::Display| h5_error(&self.path, what, e).key("data");
        if let Some(writer) = self.writer.take() {
            writer.finish().map_err(|e| err("writing chunks", &e))?;
        }
        if self.source_had_total || !self.options.keep_episode_keys {
            h5::write_int_attr(&self.data, "total", self.total).map_err(|e| err("writing total", &e))?;
        }
        if self.source_had_num_demos {
            h5::write_int_attr(&self.data, "num_demos", self.outputs.len() as i64)
                .map_err(|e| err("writing num_demos", &e))?;
        }
        if let Some(settings) = &self.options.run_settings {
            h5::write_string_attr(&self.data, "scizor_settings", settings)
                .map_err(|e| err("writing scizor_settings", &e))?;
        }
        self.write_masks()?;
        self.file.flush().map_err(|e| err("flushing the output", &e))?;
        Ok(SinkReport {
            episodes: self.outputs.len(),
            steps: self.total as usize,
            episodes_copied_whole: self.copied_whole,
        })
    }
}
