//! End-to-end checks on a real lerobot AV1 episode and on small synthetic encodes.

use std::path::{Path, PathBuf};

use scizor_video::{
    concat_copy, decode_at, decode_each, decode_rgb, probe, trim_reencode, Encoder, EncoderSettings, RgbFrame,
    VideoError,
};

const W: u32 = 64;
const H: u32 = 48;
const FPS: u32 = 30;

/// The G1 episode 1 camera video (av1, 640x480, 30 fps, 393 frames). Read in place; never copied.
fn fixture() -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(
        "../../../shared/fixtures/lerobot/v21_g1/videos/chunk-000/observation.images.cam_high/episode_000001.mp4",
    );
    assert!(p.exists(), "fixture missing: {} (the tests need /work/shared/fixtures)", p.display());
    p
}

/// Frame `k`: a per-frame base colour (scrambled by k, so neighbouring frames differ by tens of
/// levels and a wrong frame is obvious) plus gentle ramps; smooth, so lossy coding keeps it close.
fn synthetic(k: u32, w: u32, h: u32) -> Vec<u8> {
    let base = |m: u32| (k * m % 64) * 3;
    let mut v = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            v.push((base(37) + x).min(255) as u8);
            v.push((base(53) + y).min(255) as u8);
            v.push((base(29) + (x + y) / 2).min(255) as u8);
        }
    }
    v
}

fn mean_abs(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum::<f64>() / a.len() as f64
}

/// SVT-AV1 1.4 (Debian 12) refuses frames under 64x64, so AV1 clips are 64x64, H.264 ones 64x48.
fn size_for(codec: &str) -> (u32, u32) {
    if codec.contains("av1") {
        (64, 64)
    } else {
        (W, H)
    }
}

fn encode(path: &Path, codec: &str, frames: impl Iterator<Item = u32>) -> u64 {
    let (w, h) = size_for(codec);
    let settings = EncoderSettings::for_codec(codec);
    let mut enc = Encoder::create(path, w, h, FPS, &settings).unwrap();
    for k in frames {
        enc.push_rgb(&synthetic(k, w, h)).unwrap();
    }
    enc.finish().unwrap()
}

fn times(frames: std::ops::Range<u64>) -> Vec<f64> {
    frames.map(|i| i as f64 / FPS as f64).collect()
}

#[test]
fn probe_fixture() {
    let info = probe(&fixture()).unwrap();
    assert_eq!(info.codec, "av1");
    assert_eq!((info.width, info.height), (640, 480));
    assert_eq!(info.pix_fmt, "yuv420p");
    assert_eq!((info.fps_num, info.fps_den), (30, 1));
    assert_eq!((info.time_base_num, info.time_base_den), (1, 15360));
    assert_eq!(info.frame_count, 393);
    assert!((info.duration_s - 13.1).abs() < 1e-6, "{}", info.duration_s);
    assert!(!info.has_audio);
}

#[test]
fn decode_fixture_at_frame_times() {
    let f = fixture();
    // Unsorted, with a duplicate; answers come back in query order.
    let idx = [0u64, 1, 100, 392, 50, 1, 301];
    let ts: Vec<f64> = idx.iter().map(|&i| i as f64 / 30.0).collect();
    let frames = decode_at(&f, &ts, 1e-4).unwrap();
    assert_eq!(frames.len(), idx.len());
    for (fr, &i) in frames.iter().zip(&idx) {
        assert_eq!((fr.width, fr.height), (640, 480));
        assert_eq!(fr.data.len(), 640 * 480 * 3);
        assert!((fr.pts_s - i as f64 / 30.0).abs() < 1e-4, "frame {i}: pts {}", fr.pts_s);
    }
    assert_eq!(frames[1], frames[5]);
    assert_ne!(frames[0].data, frames[3].data);
    // The same frame reached by its own seek, and by decoding forward / re-seeking in a batch.
    for (k, &i) in idx.iter().enumerate() {
        let alone = decode_at(&f, &[i as f64 / 30.0], 1e-4).unwrap();
        assert_eq!(alone[0].data, frames[k].data, "frame {i} differs between single and batch decode");
    }
}

/// The streaming form answers every query, duplicates included, with the frames `decode_at`
/// returns, and `decode_rgb` (built on it) lays them out in query order.
#[test]
fn decode_each_streams_the_frames_decode_at_returns() {
    let f = fixture();
    let idx = [5u64, 0, 5, 200, 392, 3];
    let ts: Vec<f64> = idx.iter().map(|&i| i as f64 / 30.0).collect();
    let batch = decode_at(&f, &ts, 1e-4).unwrap();
    let mut seen: Vec<Option<Vec<u8>>> = vec![None; ts.len()];
    let mut order = Vec::new();
    decode_each(&f, &ts, 1e-4, |i, frame| {
        assert!(seen[i].is_none(), "query {i} answered twice");
        seen[i] = Some(frame.data.clone());
        order.push(i);
        Ok(())
    })
    .unwrap();
    for (i, frame) in seen.iter().enumerate() {
        assert_eq!(frame.as_deref(), Some(&batch[i].data[..]), "query {i} (frame {})", idx[i]);
    }
    // Answered in the file's order: by timestamp, ties in query order.
    assert_eq!(order, vec![1, 5, 0, 2, 3, 4]);
    let (shape, pixels) = decode_rgb(&f, &ts).unwrap();
    assert_eq!(shape, vec![480, 640, 3]);
    for (i, frame) in batch.iter().enumerate() {
        assert_eq!(&pixels[i * 640 * 480 * 3..(i + 1) * 640 * 480 * 3], &frame.data[..], "query {i}");
    }
    // An error from the consumer stops the stream and is returned as it is.
    let mut calls = 0;
    let err = decode_each(&f, &ts, 1e-4, |_, _| {
        calls += 1;
        Err(VideoError::Invalid { path: f.clone(), message: "stop here".into() })
    })
    .unwrap_err();
    assert!(err.to_string().contains("stop here"), "{err}");
    assert_eq!(calls, 1);
}

#[test]
fn decode_fixture_all_frames_in_one_pass() {
    let frames = decode_at(&fixture(), &times(0..393), 1e-4).unwrap();
    assert_eq!(frames.len(), 393);
    for (i, fr) in frames.iter().enumerate() {
        assert!((fr.pts_s - i as f64 / 30.0).abs() < 1e-4);
    }
}

#[test]
fn decode_off_by_half_a_frame_is_an_error() {
    let f = fixture();
    let err = decode_at(&f, &[10.5 / 30.0], 1e-4).unwrap_err();
    match &err {
        VideoError::Timestamp { path, timestamp_s, nearest_s: Some(n), .. } => {
            assert_eq!(path, &f);
            assert!((timestamp_s - 10.5 / 30.0).abs() < 1e-12);
            assert!((n - 10.0 / 30.0).abs() < 1e-4 || (n - 11.0 / 30.0).abs() < 1e-4);
        }
        other => panic!("expected a timestamp error, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("episode_000001.mp4") && msg.contains("0.35"), "{msg}");
    // Past the end: the last frame is nearest, and too far away.
    assert!(matches!(decode_at(&f, &[20.0], 1e-4), Err(VideoError::Timestamp { .. })));
}

fn roundtrip(codec: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{codec}.mp4"));
    assert_eq!(encode(&path, codec, 0..32), 32);
    let info = probe(&path).unwrap();
    assert_eq!(info.frame_count, 32);
    assert_eq!((info.fps_num, info.fps_den), (30, 1));
    let (w, h) = size_for(codec);
    assert_eq!((info.width, info.height), (w, h));
    assert_eq!(info.pix_fmt, "yuv420p");
    assert!((info.duration_s - 32.0 / 30.0).abs() < 1e-3, "{}", info.duration_s);
    let frames = decode_at(&path, &times(0..32), 1e-4).unwrap();
    for (k, fr) in frames.iter().enumerate() {
        assert!((fr.pts_s - k as f64 / 30.0).abs() < 1e-4, "{codec} frame {k}: pts {}", fr.pts_s);
        let err = mean_abs(&fr.data, &synthetic(k as u32, w, h));
        assert!(err < 12.0, "{codec} frame {k}: mean abs error {err}");
    }
}

#[test]
fn roundtrip_libx264() {
    roundtrip("libx264");
    // lerobot's alias.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("h.mp4");
    assert_eq!(encode(&p, "h264", 0..4), 4);
    assert_eq!(probe(&p).unwrap().codec, "h264");
}

#[test]
fn roundtrip_libsvtav1() {
    roundtrip("libsvtav1");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.mp4");
    let mut enc = Encoder::create(&p, 64, 64, FPS, &EncoderSettings::default()).unwrap();
    enc.push_rgb(&synthetic(0, 64, 64)).unwrap();
    assert_eq!(enc.finish().unwrap(), 1);
    assert_eq!(probe(&p).unwrap().codec, "av1");
    // 64x48 is below SVT-AV1's minimum: a clear error naming the file, not a crash.
    let err = Encoder::create(&p, 64, 48, FPS, &EncoderSettings::default()).err().unwrap();
    assert!(err.to_string().contains("a.mp4") && err.to_string().contains("64x64"), "{err}");
}

#[test]
fn encoder_rejects_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("odd.mp4");
    let err = Encoder::create(&p, 63, 48, FPS, &EncoderSettings::for_codec("libx264")).err().unwrap();
    assert!(matches!(err, VideoError::Invalid { .. }) && err.to_string().contains("odd.mp4"), "{err}");
    let err =
        Encoder::create(&p, W, H, FPS, &EncoderSettings { codec: "nope".into(), ..Default::default() }).err().unwrap();
    assert!(err.to_string().contains("nope"), "{err}");
    // A numeric SVT-AV1 preset is not an x264 preset.
    assert!(Encoder::create(&p, W, H, FPS, &EncoderSettings { codec: "libx264".into(), ..Default::default() }).is_err());
    let mut enc = Encoder::create(&p, W, H, FPS, &EncoderSettings::for_codec("libx264")).unwrap();
    assert!(enc.push_rgb(&[0u8; 10]).is_err());
}

#[test]
fn concat_two_clips() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, out) = (dir.path().join("a.mp4"), dir.path().join("b.mp4"), dir.path().join("out.mp4"));
    encode(&a, "libx264", 0..32);
    encode(&b, "libx264", 10..30); // 20 frames, content of synthetic frames 10..30
    let starts = concat_copy(&[a.clone(), b.clone()], &out).unwrap();
    assert_eq!(starts.len(), 2);
    assert_eq!(starts[0], 0.0);
    assert!((starts[1] - 32.0 / 30.0).abs() < 1e-9, "{starts:?}");
    let info = probe(&out).unwrap();
    assert_eq!(info.frame_count, 52);
    assert_eq!((info.fps_num, info.fps_den), (30, 1));
    assert_eq!(info.codec, "h264");
    let all: Vec<f64> = (0..52).map(|i| i as f64 / 30.0).collect();
    let frames = decode_at(&out, &all, 1e-4).unwrap();
    for (i, fr) in frames.iter().enumerate() {
        let k = if i < 32 { i as u32 } else { i as u32 - 32 + 10 };
        let err = mean_abs(&fr.data, &synthetic(k, W, H));
        assert!(err < 12.0, "output frame {i}: mean abs error {err}");
    }
    // The second episode, addressed the v3 way: from_timestamp + j/fps.
    let ts: Vec<f64> = (0..20).map(|j| starts[1] + j as f64 / 30.0).collect();
    let second = decode_at(&out, &ts, 1e-4).unwrap();
    for (j, fr) in second.iter().enumerate() {
        assert!(mean_abs(&fr.data, &synthetic(10 + j as u32, W, H)) < 12.0);
    }

    // Mismatched inputs: the odd file is named.
    let c = dir.path().join("c.mp4");
    encode(&c, "libsvtav1", 0..4);
    let err = concat_copy(&[a.clone(), c.clone()], &dir.path().join("bad.mp4")).unwrap_err();
    assert!(err.to_string().contains("c.mp4") && err.to_string().contains("codec"), "{err}");
}

#[test]
fn trim_frames_5_to_20() {
    let dir = tempfile::tempdir().unwrap();
    let (src, out) = (dir.path().join("src.mp4"), dir.path().join("trim.mp4"));
    encode(&src, "libx264", 0..32);
    let n = trim_reencode(&src, 5, 20, FPS, &out, &EncoderSettings::for_codec("libx264")).unwrap();
    assert_eq!(n, 15);
    let info = probe(&out).unwrap();
    assert_eq!(info.frame_count, 15);
    assert_eq!((info.fps_num, info.fps_den), (30, 1));
    let frames: Vec<RgbFrame> = decode_at(&out, &times(0..15), 1e-4).unwrap();
    for (j, fr) in frames.iter().enumerate() {
        assert!((fr.pts_s - j as f64 / 30.0).abs() < 1e-4);
        // The best-matching source frame is exactly 5 + j.
        let errs: Vec<f64> = (0..32).map(|k| mean_abs(&fr.data, &synthetic(k, W, H))).collect();
        let best = (0..32).min_by(|&a, &b| errs[a].total_cmp(&errs[b])).unwrap();
        assert_eq!(best, 5 + j, "trimmed frame {j}: errors {errs:?}");
        assert!(errs[5 + j] < 12.0);
    }
    // Past the end of the source is an error, not a repeated last frame.
    assert!(
        trim_reencode(&src, 20, 40, FPS, &dir.path().join("t2.mp4"), &EncoderSettings::for_codec("libx264")).is_err()
    );
}

#[test]
fn errors_name_the_file() {
    let err = probe(Path::new("/nonexistent/x.mp4")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/x.mp4"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mp4");
    std::fs::write(&junk, b"not a video at all").unwrap();
    assert!(probe(&junk).unwrap_err().to_string().contains("junk.mp4"));
    assert!(decode_at(&junk, &[0.0], 1e-4).unwrap_err().to_string().contains("junk.mp4"));
}

#[test]
fn encoder_is_send() {
    // Sinks encode episodes on worker threads.
    fn assert_send<T: Send>() {}
    assert_send::<Encoder>();
}
