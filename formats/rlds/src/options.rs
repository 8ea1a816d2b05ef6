//! The RLDS driver's own write options, as typed clap arguments: the CLI composes them with
//! the other drivers' (and refuses them for another output format); the sink reads them back
//! from `SinkOptions::format`.

/// How an RLDS output is named, sharded and filled.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
#[command(next_help_heading = "RLDS output options")]
pub struct RldsWriteOptions {
    /// Output dataset name: the TFDS name the folder and shards are named after (default: the
    /// source's, so Octo and OpenVLA configs find it unchanged)
    #[arg(long)]
    pub name: Option<String>,
    /// Target size of one shard file, e.g. 256MiB, 1GB
    #[arg(long, value_parser = parse_size)]
    pub shard_size: Option<u64>,
    /// How raw camera images (and decoded video frames) are encoded
    #[arg(long, value_parser = ["png", "jpeg"])]
    pub image_format: Option<String>,
    /// Write `action` as the 7-DoF delta end-effector vector [dx, dy, dz, droll, dpitch,
    /// dyaw, gripper (1 = open)] formed by the dataset's OXE profile; the native action is
    /// kept as `action_native`
    #[arg(long)]
    pub unify_actions: bool,
}

/// `256MiB`, `1GB`, `500k`, `1048576`: binary and decimal units.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let text = text.trim();
    let split = text.find(|c: char| !c.is_ascii_digit() && c != '.').unwrap_or(text.len());
    let (number, unit) = text.split_at(split);
    let value: f64 = number.parse().map_err(|_| format!("{text:?} is not a size like 256MiB"))?;
    let scale = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "m" | "mb" => 1e6,
        "g" | "gb" => 1e9,
        "kib" => 1024.0,
        "mib" => 1024.0 * 1024.0,
        "gib" => 1024.0 * 1024.0 * 1024.0,
        other => return Err(format!("unknown size unit {other:?} (use B, kB, MB, GB, KiB, MiB, GiB)")),
    };
    let bytes = value * scale;
    if bytes < 1.0 {
        return Err(format!("{text:?}: a size must be at least one byte"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::parse_size;

    #[test]
    fn sizes_take_binary_and_decimal_units() {
        assert_eq!(parse_size("256MiB").unwrap(), 256 << 20);
        assert_eq!(parse_size("1GB").unwrap(), 1_000_000_000);
        assert_eq!(parse_size("500k").unwrap(), 500_000);
        assert_eq!(parse_size("1048576").unwrap(), 1 << 20);
        assert!(parse_size("0.1").is_err());
        assert!(parse_size("12 parsecs").is_err());
    }
}
