//! The LeRobot driver's own write options, as typed clap arguments: the CLI composes them with
//! the other drivers' (and refuses them for another output format); the sink reads them back
//! from `SinkOptions::format`.

/// Which LeRobot layout is written and how its cameras are stored.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
#[command(next_help_heading = "LeRobot output options")]
pub struct LeRobotWriteOptions {
    /// LeRobot version to write: v3.0 (lerobot >= 0.4) or v2.1 (lerobot <= 0.3.3)
    #[arg(long, value_parser = ["v3.0", "v2.1"])]
    pub lerobot_version: Option<String>,
    /// Codec for video the output encodes (default lerobot's: libsvtav1 AV1, g=2, crf 30)
    #[arg(long, value_parser = ["libsvtav1", "av1", "libx264", "h264", "libaom-av1"])]
    pub vcodec: Option<String>,
    /// Camera frames as MP4 video or as per-frame PNG image columns
    #[arg(long, value_parser = ["video", "image"])]
    pub images: Option<String>,
}
