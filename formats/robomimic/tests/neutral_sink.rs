//! Writing robomimic HDF5 from a non-robomimic Source, through the neutral model: a tiny
//! in-memory source shaped like an RLDS episode (source key names, PNG frames, bool flags),
//! written with `RobomimicDriver::create` and read back with `RobomimicSource` and hdf5.

use std::any::Any;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use scizor_episode::{
    AttrValue, Column, DType, DatasetInfo, Driver, DriverError, Episode, EpisodeEntry, EpisodeScores, FrameRole,
    NumericColumn, Provenance, Segment, SinkOptions, Source,
};
use scizor_robomimic::{robomimic_key, RobomimicDriver, RobomimicSource, SAMPLE_MASK};

const LENS: [usize; 2] = [6, 4];
const IMAGE_W: u32 = 8;
const IMAGE_H: u32 = 5;

struct MemorySource {
    info: DatasetInfo,
    entries: Vec<EpisodeEntry>,
    episodes: Vec<Episode>,
}

impl Source for MemorySource {
    fn info(&self) -> &DatasetInfo {
        &self.info
    }
    fn episodes(&self) -> &[EpisodeEntry] {
        &self.entries
    }
    fn read_episode(&self, index: usize) -> Result<Episode, DriverError> {
        self.episodes
            .get(index)
            .cloned()
            .ok_or_else(|| DriverError::new(&self.info.path, format!("no episode {index}")))
    }
    fn native_scores(&self, _index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        Ok(None)
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

fn action_values(ep: usize, len: usize) -> Vec<f32> {
    // Values with full mantissas (thirds), so a lossy path would show.
    (0..len * 7).map(|i| (ep * 100 + i) as f32 / 3.0 - 1.0).collect()
}

fn pixels(ep: usize, t: usize, w: u32, h: u32) -> image::RgbImage {
    image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 30) as u8, (y * 50) as u8, (ep * 100 + t * 7) as u8]))
}

fn png(image: &image::RgbImage) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    image.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

fn bools(values: impl IntoIterator<Item = bool>) -> Column {
    Column::Numeric(NumericColumn::new(DType::Bool, vec![], values.into_iter().map(u8::from).collect()))
}

fn episode(ep: usize, len: usize, frame_size: impl Fn(usize) -> (u32, u32)) -> Episode {
    let mut steps = BTreeMap::new();
    let actions: Vec<u8> = action_values(ep, len).iter().flat_map(|v| v.to_le_bytes()).collect();
    steps.insert("action".to_string(), Column::Numeric(NumericColumn::new(DType::F32, vec![7], actions)));
    let state: Vec<f64> = (0..len * 3).map(|i| ep as f64 + i as f64 * 0.1).collect();
    steps.insert("observation/state".to_string(), Column::Numeric(NumericColumn::from_f64(vec![3], &state)));
    let frames = (0..len)
        .map(|t| {
            let (w, h) = frame_size(t);
            png(&pixels(ep, t, w, h))
        })
        .collect();
    steps.insert("observation/image".to_string(), Column::EncodedImages { format: "png".into(), frames });
    steps.insert("is_terminal".to_string(), bools((0..len).map(|t| ep == 0 && t == len - 1)));
    steps.insert("is_first".to_string(), bools((0..len).map(|t| t == 0)));
    steps.insert("is_last".to_string(), bools((0..len).map(|t| t == len - 1)));
    let rewards: Vec<u8> = (0..len).flat_map(|t| (t as f32 * 0.5).to_le_bytes()).collect();
    steps.insert("reward".to_string(), Column::Numeric(NumericColumn::new(DType::F32, vec![], rewards)));
    steps.insert("language_instruction".to_string(), Column::Text(vec![format!("pick up cube {ep}"); len]));
    let mut values = BTreeMap::new();
    values.insert(
        "episode_metadata/seed".to_string(),
        NumericColumn::new(DType::I64, vec![2], [ep as i64, 42].iter().flat_map(|v| v.to_le_bytes()).collect()),
    );
    let mut attributes = BTreeMap::new();
    attributes.insert("operator".to_string(), AttrValue::Text("alice".into()));
    attributes.insert("success".to_string(), AttrValue::Int(1));
    attributes.insert("weights".to_string(), AttrValue::FloatArray(vec![0.25, 0.5]));
    attributes.insert("blob".to_string(), AttrValue::Opaque("compound".into()));
    Episode {
        key: format!("train[{ep}]"),
        len,
        steps,
        values,
        attributes,
        provenance: Provenance {
            source_file: PathBuf::from(format!("/memory/toy-train.tfrecord-0000{ep}")),
            source_key: format!("train[{ep}]"),
            source_start: 0,
            source_end: len,
        },
        fps: Some(10.0),
        timestamps: None,
    }
}

fn source_with(frame_size: impl Fn(usize, usize) -> (u32, u32)) -> MemorySource {
    let episodes: Vec<Episode> =
        LENS.iter().enumerate().map(|(ep, len)| episode(ep, *len, |t| frame_size(ep, t))).collect();
    MemorySource {
        info: DatasetInfo {
            format: "memory".into(),
            path: PathBuf::from("/memory/toy"),
            name: "toy_pick".into(),
            fps: Some(10.0),
            fps_source: "test".into(),
            features: vec![],
            attributes: vec![],
            subsets: vec![],
            size_bytes: 0,
            action: None,
            topics: vec![],
            roles: Default::default(),
        },
        entries: episodes.iter().map(|e| EpisodeEntry { key: e.key.clone(), len: e.len }).collect(),
        episodes,
    }
}

fn source() -> MemorySource {
    source_with(|_, _| (IMAGE_W, IMAGE_H))
}

fn segment(src: &MemorySource, index: usize, start: usize, end: usize) -> Segment {
    let len = src.entries[index].len;
    Segment {
        source_index: index,
        source_key: src.entries[index].key.clone(),
        start,
        end,
        roles: (start..end).map(|t| if t == start { FrameRole::Context } else { FrameRole::Sample }).collect(),
        source_len: len,
        scores: None,
    }
}

fn whole(src: &MemorySource, index: usize) -> Segment {
    let mut s = segment(src, index, 0, src.entries[index].len);
    s.roles = vec![FrameRole::Sample; s.len()];
    s
}

fn write(
    path: &Path,
    src: &MemorySource,
    segments: &[Vec<Segment>],
    options: &SinkOptions,
) -> Result<Vec<String>, DriverError> {
    let mut sink = RobomimicDriver.create(path, src, options)?;
    let mut keys = Vec::new();
    for per_episode in segments {
        keys.extend(sink.write_episode(src, per_episode)?);
    }
    let report = sink.finish()?;
    assert_eq!(report.episodes, keys.len());
    assert_eq!(report.episodes_copied_whole, 0);
    Ok(keys)
}

fn numeric<'a>(ep: &'a Episode, key: &str) -> &'a NumericColumn {
    ep.numeric(key)
        .unwrap_or_else(|| panic!("{key} is missing or not numeric: {:?}", ep.steps.keys().collect::<Vec<_>>()))
}

#[test]
fn writes_every_episode_of_a_foreign_source() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.hdf5");
    let src = source();
    let keys = write(&path, &src, &[vec![whole(&src, 0)], vec![whole(&src, 1)]], &SinkOptions::default()).unwrap();
    assert_eq!(keys, vec!["demo_0", "demo_1"]);

    let out = RobomimicSource::open(&path).unwrap();
    let entries: Vec<(String, usize)> = out.episodes().iter().map(|e| (e.key.clone(), e.len)).collect();
    assert_eq!(entries, vec![("demo_0".to_string(), 6), ("demo_1".to_string(), 4)]);
    assert_eq!(out.info().fps, Some(10.0), "control_freq read back from env_args");

    for (ep, len) in LENS.iter().enumerate() {
        let got = out.read_episode(ep).unwrap();
        let want = &src.episodes[ep];
        let mut keys: Vec<&str> = got.steps.keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(keys, vec!["actions", "dones", "language_instruction", "obs/image", "obs/state", "rewards"]);

        let actions = numeric(&got, "actions");
        assert_eq!((actions.dtype, actions.step_shape.clone()), (DType::F32, vec![7]));
        assert_eq!(Some(actions), want.numeric("action"), "actions are bit-equal");
        assert_eq!(Some(numeric(&got, "obs/state")), want.numeric("observation/state"));
        assert_eq!(Some(numeric(&got, "rewards")), want.numeric("reward"));

        let dones = numeric(&got, "dones");
        assert_eq!(dones.dtype, DType::I64);
        let expected: Vec<f64> = (0..*len).map(|t| if ep == 0 && t == len - 1 { 1.0 } else { 0.0 }).collect();
        assert_eq!(dones.to_f64(), expected);

        let image = numeric(&got, "obs/image");
        assert_eq!((image.dtype, image.step_shape.clone()), (DType::U8, vec![IMAGE_H as usize, IMAGE_W as usize, 3]));
        for t in 0..*len {
            assert_eq!(
                image.step(t).unwrap(),
                pixels(ep, t, IMAGE_W, IMAGE_H).as_raw().as_slice(),
                "episode {ep} frame {t}"
            );
        }

        assert_eq!(got.steps["language_instruction"], Column::Text(vec![format!("pick up cube {ep}"); *len]));
        let seed = &got.values["episode_metadata/seed"];
        assert_eq!((seed.dtype, seed.step_shape.clone(), seed.to_f64()), (DType::I64, vec![2], vec![ep as f64, 42.0]));

        assert_eq!(got.attributes["num_samples"], AttrValue::Int(*len as i64));
        assert_eq!(got.attributes["operator"], AttrValue::Text("alice".into()));
        assert_eq!(got.attributes["success"], AttrValue::Int(1));
        assert_eq!(got.attributes["weights"], AttrValue::FloatArray(vec![0.25, 0.5]));
        assert!(!got.attributes.contains_key("blob"), "opaque attributes are skipped");
        let AttrValue::Text(meta) = &got.attributes["ep_meta"] else { panic!("ep_meta is not text") };
        let meta: serde_json::Value = serde_json::from_str(meta).unwrap();
        assert_eq!(meta["lang"], format!("pick up cube {ep}"));
    }

    let file = hdf5::File::open(&path).unwrap();
    let data = file.group("data").unwrap();
    let total = data.attr("total").unwrap();
    assert_eq!(
        total.dtype().unwrap().to_descriptor().unwrap(),
        hdf5::types::TypeDescriptor::Integer(hdf5::types::IntSize::U8)
    );
    assert_eq!(total.read_scalar::<i64>().unwrap(), 10);
    let num_samples = data.group("demo_0").unwrap().attr("num_samples").unwrap();
    assert_eq!(
        num_samples.dtype().unwrap().to_descriptor().unwrap(),
        hdf5::types::TypeDescriptor::Integer(hdf5::types::IntSize::U8)
    );
    let env_args: hdf5::types::VarLenUnicode = data.attr("env_args").unwrap().read_scalar().unwrap();
    let env_args: serde_json::Value = serde_json::from_str(env_args.as_str()).unwrap();
    assert_eq!(env_args["env_name"], "toy_pick");
    assert_eq!(env_args["type"], 2);
    assert_eq!(env_args["env_kwargs"]["control_freq"], 10.0);
    let image = file.dataset("data/demo_0/obs/image").unwrap();
    assert!(matches!(image.filters().as_slice(), [hdf5::filters::Filter::Deflate(4)]), "{:?}", image.filters());
    assert_eq!(image.chunk().unwrap()[1..], [IMAGE_H as usize, IMAGE_W as usize, 3]);
    assert!(file.group("mask").is_err(), "no filter keys without a source of members");

    let violations = RobomimicDriver.validate(&path).unwrap();
    assert!(violations.is_empty(), "{violations:?}");
}

#[test]
fn a_segment_writes_its_rows_with_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.hdf5");
    let src = source();
    let options = SinkOptions { record_provenance: true, ..Default::default() };
    let keys = write(&path, &src, &[vec![segment(&src, 0, 2, 5)]], &options).unwrap();
    assert_eq!(keys, vec!["demo_0"]);

    let out = RobomimicSource::open(&path).unwrap();
    assert_eq!(out.episodes()[0].len, 3);
    let got = out.read_episode(0).unwrap();
    let actions = numeric(&got, "actions");
    assert_eq!(actions.len(), 3);
    let want = src.episodes[0].numeric("action").unwrap().slice(2, 5);
    assert_eq!(actions, &want);
    let image = numeric(&got, "obs/image");
    for (row, t) in (2..5).enumerate() {
        assert_eq!(image.step(row).unwrap(), pixels(0, t, IMAGE_W, IMAGE_H).as_raw().as_slice());
    }
    assert_eq!(numeric(&got, "dones").to_f64(), vec![0.0, 0.0, 0.0], "a cut is a truncation, not a terminal");
    assert_eq!(got.attributes["scizor_source_demo"], AttrValue::Text("train[0]".into()));
    assert_eq!(got.attributes["scizor_source_start"], AttrValue::Int(2));
    assert_eq!(got.attributes["scizor_source_end"], AttrValue::Int(5));
    assert_eq!(numeric(&got, SAMPLE_MASK).to_f64(), vec![0.0, 1.0, 1.0]);

    let file = hdf5::File::open(&path).unwrap();
    assert_eq!(file.group("data").unwrap().attr("total").unwrap().read_scalar::<i64>().unwrap(), 3);
}

#[test]
fn frames_of_two_sizes_are_an_error_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sizes.hdf5");
    let src = source_with(|ep, t| if ep == 1 && t == 2 { (IMAGE_W * 2, IMAGE_H) } else { (IMAGE_W, IMAGE_H) });
    let err = write(&path, &src, &[vec![whole(&src, 0)], vec![whole(&src, 1)]], &SinkOptions::default()).unwrap_err();
    assert_eq!(err.location.key.as_deref(), Some("observation/image"));
    assert_eq!(err.location.episode.as_deref(), Some("train[1]"));
    assert_eq!(err.location.file, PathBuf::from("/memory/toy-train.tfrecord-00001"));
    let text = err.to_string();
    assert!(text.contains("observation/image") && text.contains("frame 2") && text.contains("5x16x3"), "{text}");
}

#[test]
fn video_frames_are_decoded_and_a_missing_video_is_an_error_naming_key_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut src = source();
    let len = src.episodes[0].len;
    src.episodes[0].steps.insert(
        "observation/wrist".into(),
        Column::VideoFrames {
            file: "videos/wrist.mp4".into(),
            timestamps: (0..len).map(|t| t as f64 / 10.0).collect(),
        },
    );
    let err =
        write(&dir.path().join("video.hdf5"), &src, &[vec![whole(&src, 0)]], &SinkOptions::default()).unwrap_err();
    assert_eq!(err.location.key.as_deref(), Some("observation/wrist"));
    // Frames are decoded from the video (tests/lerobot.rs writes real ones back to robomimic);
    // a video that is not there fails with the key and the file.
    assert!(err.message.contains("videos/wrist.mp4") && err.message.contains("cannot open video"), "{err}");
}

#[test]
fn colliding_names_are_an_error_not_an_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let mut src = source();
    let actions = src.episodes[0].steps["action"].clone();
    src.episodes[0].steps.insert("actions".into(), actions);
    let err =
        write(&dir.path().join("clash.hdf5"), &src, &[vec![whole(&src, 0)]], &SinkOptions::default()).unwrap_err();
    assert!(err.to_string().contains("would be written as actions"), "{err}");
}

#[test]
fn key_mapping_follows_robomimic_names() {
    assert_eq!(robomimic_key("observation/image").as_deref(), Some("obs/image"));
    assert_eq!(robomimic_key("obs/agentview_image").as_deref(), Some("obs/agentview_image"));
    assert_eq!(robomimic_key("observation").as_deref(), Some("obs/observation"));
    assert_eq!(robomimic_key("action").as_deref(), Some("actions"));
    assert_eq!(robomimic_key("reward").as_deref(), Some("rewards"));
    assert_eq!(robomimic_key("is_terminal").as_deref(), Some("dones"));
    assert_eq!(robomimic_key("is_first"), None);
    assert_eq!(robomimic_key("is_last"), None);
    assert_eq!(robomimic_key("discount").as_deref(), Some("discount"));
    assert_eq!(robomimic_key("action_dict/gripper").as_deref(), Some("action_dict/gripper"));
}

#[test]
fn jpeg_frames_decode_to_raw_pixels_and_empty_arrays_stay_attributes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("jpeg.hdf5");
    let mut src = source();
    let len = src.episodes[0].len;
    let frames = (0..len)
        .map(|t| {
            let mut out = Cursor::new(Vec::new());
            image::RgbImage::from_pixel(16, 12, image::Rgb([200, 100, (t * 20) as u8]))
                .write_to(&mut out, image::ImageFormat::Jpeg)
                .unwrap();
            out.into_inner()
        })
        .collect();
    src.episodes[0]
        .steps
        .insert("observation/wrist_image".into(), Column::EncodedImages { format: "jpeg".into(), frames });
    src.episodes[0].attributes.insert("tags".into(), AttrValue::IntArray(vec![]));
    write(&path, &src, &[vec![whole(&src, 0)]], &SinkOptions::default()).unwrap();

    let got = RobomimicSource::open(&path).unwrap().read_episode(0).unwrap();
    let wrist = numeric(&got, "obs/wrist_image");
    assert_eq!((wrist.dtype, wrist.step_shape.clone(), wrist.len()), (DType::U8, vec![12, 16, 3], len));
    for t in 0..len {
        let want = [200i32, 100, (t * 20) as i32];
        for px in wrist.step(t).unwrap().chunks_exact(3) {
            assert!(px.iter().zip(want).all(|(g, w)| (*g as i32 - w).abs() <= 4), "frame {t}: {px:?} vs {want:?}");
        }
    }
    assert_eq!(got.attributes["tags"], AttrValue::IntArray(vec![]));
}
