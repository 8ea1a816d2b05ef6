//! The stable codes of LeRobot's validate (docs/validate.md lists them).

pub use scizor_episode::Check;

pub const INFO: Check = Check::error(
    "LR001",
    "meta/info.json is readable and declares version, fps, features and paths",
    "lerobot cannot load the dataset without it; restore it from the source",
);
pub const DEFAULT_FEATURE: Check = Check::error(
    "LR002",
    "info.json declares the default features",
    "timestamp, frame_index, episode_index, index and task_index are in every LeRobot dataset; declare them",
);
pub const TABLES: Check = Check::error(
    "LR003",
    "the episode and task tables are readable",
    "restore meta/episodes* and meta/tasks* from the source",
);
pub const TOTAL_EPISODES: Check = Check::error(
    "LR010",
    "total_episodes is the episode table's row count",
    "`validate --fix` rewrites the totals from the tables",
)
.fixable();
pub const TOTAL_FRAMES: Check = Check::error(
    "LR011",
    "total_frames is the sum of episode lengths",
    "`validate --fix` rewrites the totals from the tables",
)
.fixable();
pub const TOTAL_TASKS: Check = Check::error(
    "LR012",
    "total_tasks is the task table's row count",
    "`validate --fix` rewrites the totals from the tables",
)
.fixable();
pub const SPLITS: Check =
    Check::warning("LR013", "splits.train spans every episode", "`validate --fix` rewrites splits.train as \"0:N\"")
        .fixable();
pub const TOTAL_VIDEOS: Check = Check::error(
    "LR014",
    "v2.1 total_videos is cameras x episodes",
    "`validate --fix` rewrites the totals from the tables",
)
.fixable();
pub const STATS_MISSING: Check = Check::error(
    "LR020",
    "meta/stats.json exists (v2.0, v3.0)",
    "lerobot normalizes with it; `validate --fix` writes the numeric features' stats (camera stats need a conversion)",
)
.fixable();
pub const STATS_ENTRY: Check = Check::error(
    "LR021",
    "meta/stats.json has an entry for every non-string feature",
    "`validate --fix` writes the numeric ones; a camera's entry needs a conversion (which decodes frames)",
)
.fixable();
pub const EPISODE_STATS: Check = Check::warning(
    "LR022",
    "per-episode stats match the stats recomputed from the data",
    "stale per-episode stats mislead aggregation; convert the dataset to rewrite them",
);
pub const GLOBAL_STATS: Check = Check::warning(
    "LR023",
    "meta/stats.json matches the stats recomputed from the data",
    "policies normalize with these stats; `validate --fix` recomputes the numeric features' entries",
)
.fixable();
pub const EPISODE_INDEX: Check = Check::error(
    "LR030",
    "episodes are numbered 0..N-1 in table order",
    "renumber the episodes (convert the dataset to itself)",
);
pub const INDEX_RANGE: Check = Check::error(
    "LR031",
    "episodes' global index ranges are contiguous and as long as the episodes",
    "rewrite dataset_from_index / dataset_to_index (convert the dataset to itself)",
);
pub const TASK_UNKNOWN: Check = Check::error(
    "LR032",
    "every episode's task is in the task table",
    "add the task to meta/tasks or correct the episode's tasks",
);
pub const TASK_INDEX: Check = Check::error(
    "LR033",
    "every frame's task_index is in the task table",
    "add the task to meta/tasks or correct task_index",
);
pub const TASK_UNUSED: Check = Check::warning(
    "LR034",
    "every task of the task table is referenced",
    "drop the unused task (a trimmed dataset keeps tasks no episode has)",
);
pub const VIDEO_MISSING: Check = Check::error(
    "LR040",
    "every episode's video files exist",
    "restore the MP4 (a partial download?) or drop the episode",
);
pub const VIDEO_SPAN: Check = Check::error(
    "LR041",
    "v3.0 video spans start before they end",
    "rewrite the episode's videos/<key>/from_timestamp and to_timestamp",
);
pub const VIDEO_SPAN_LENGTH: Check = Check::error(
    "LR042",
    "v3.0 video spans last length / fps",
    "the span does not cover the episode's frames; re-encode or rewrite the span",
);
pub const VIDEO_OVERLAP: Check = Check::error(
    "LR043",
    "v3.0 episodes of one video file do not overlap",
    "two episodes claim the same frames; rewrite the spans",
);
pub const VIDEO_SHORT: Check = Check::error(
    "LR044",
    "video files hold every frame the rows need",
    "frames past the video's end cannot be decoded; re-encode the video from the source",
);
pub const VIDEO_LONG: Check = Check::warning(
    "LR045",
    "v2.x episode videos have as many frames as rows",
    "extra frames are never shown to a policy; re-encode the episode's video",
);
pub const VIDEO_FPS: Check = Check::warning(
    "LR046",
    "videos are encoded at info.json's fps",
    "lerobot seeks frames by timestamp; at another rate it decodes the wrong frames",
);
pub const EPISODE_ROWS: Check = Check::error(
    "LR050",
    "every episode's rows are readable and as many as its length",
    "restore the Parquet file from the source",
);
pub const FEATURE_MISSING: Check = Check::error(
    "LR051",
    "every declared non-video feature is a data column",
    "declare only what the Parquet files store",
);
pub const VIDEO_AS_COLUMN: Check = Check::error(
    "LR052",
    "video features are not stored as data columns",
    "video features live in MP4s; drop the column or declare it as image",
);
pub const FRAME_INDEX: Check =
    Check::error("LR053", "frame_index runs 0..length-1", "renumber the frames (convert the dataset to itself)");
pub const GLOBAL_INDEX: Check = Check::error(
    "LR054",
    "index runs through the episode's global range",
    "renumber the frames (convert the dataset to itself)",
);
pub const TIMESTAMPS: Check = Check::error(
    "LR055",
    "timestamps lie on the fps grid: frame_index / fps",
    "lerobot's check_timestamps_sync refuses off-grid timestamps (1e-4 s tolerance); resample the episode",
);

/// Every code LeRobot's validate reports.
pub static CHECKS: &[Check] = &[
    INFO,
    DEFAULT_FEATURE,
    TABLES,
    TOTAL_EPISODES,
    TOTAL_FRAMES,
    TOTAL_TASKS,
    SPLITS,
    TOTAL_VIDEOS,
    STATS_MISSING,
    STATS_ENTRY,
    EPISODE_STATS,
    GLOBAL_STATS,
    EPISODE_INDEX,
    INDEX_RANGE,
    TASK_UNKNOWN,
    TASK_INDEX,
    TASK_UNUSED,
    VIDEO_MISSING,
    VIDEO_SPAN,
    VIDEO_SPAN_LENGTH,
    VIDEO_OVERLAP,
    VIDEO_SHORT,
    VIDEO_LONG,
    VIDEO_FPS,
    EPISODE_ROWS,
    FEATURE_MISSING,
    VIDEO_AS_COLUMN,
    FRAME_INDEX,
    GLOBAL_INDEX,
    TIMESTAMPS,
];
