//! LeRobot metadata: info.json, and the v2.x episode, task and stats tables (JSON lines) read
//! through a v2.1 dataset's info. The first byte picks the file the rest of the input becomes.
#![no_main]
use libfuzzer_sys::fuzz_target;
use scizor_lerobot::meta::{read_episodes, read_tasks, Info};

/// A minimal v2.1 info.json, written for this target.
const INFO: &str = r#"{"codebase_version": "v2.1", "robot_type": "fuzz", "total_episodes": 2, "total_frames": 4,
 "total_tasks": 1, "total_videos": 0, "total_chunks": 1, "chunks_size": 1000, "fps": 10,
 "splits": {"train": "0:2"}, "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
 "video_path": null, "features": {"action": {"dtype": "float32", "shape": [2], "names": null},
 "timestamp": {"dtype": "float32", "shape": [1], "names": null}}}"#;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else { return };
    let dir = tempfile::tempdir().unwrap();
    let meta = dir.path().join("meta");
    std::fs::create_dir(&meta).unwrap();
    let file = match pick % 4 {
        0 => "info.json",
        1 => "episodes.jsonl",
        2 => "tasks.jsonl",
        _ => "episodes_stats.jsonl",
    };
    if file != "info.json" {
        std::fs::write(meta.join("info.json"), INFO).unwrap();
        std::fs::write(meta.join("episodes.jsonl"), "{\"episode_index\": 0, \"tasks\": [\"t\"], \"length\": 2}\n{\"episode_index\": 1, \"tasks\": [\"t\"], \"length\": 2}\n").unwrap();
        std::fs::write(meta.join("tasks.jsonl"), "{\"task_index\": 0, \"task\": \"t\"}\n").unwrap();
    }
    std::fs::write(meta.join(file), rest).unwrap();
    if let Ok(info) = Info::read(dir.path()) {
        let _ = read_episodes(dir.path(), &info);
        let _ = read_tasks(dir.path(), &info);
    }
});
