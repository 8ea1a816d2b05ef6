//! The report page: one HTML file with its style inline, figures as inline SVG and
//! thumbnails as PNG data URIs, so it opens anywhere with nothing beside it and needs no
//! script.
//!
//! Numbers a program may want to check carry `data-key` / `data-value` attributes with the
//! exact value (the visible text is rounded or grouped for reading).

use std::fmt::Write;

use base64::Engine;
use scizor_episode::{DatasetInfo, EpisodeEntry};

use super::svg::{self, esc, Histogram, Timeline};
use super::thumbs::Strip;
use super::{reason_label, Counts, Decision, MAX_TIMELINES};
use crate::curation::decision::REASONS;
use crate::curation::plan::Chunking;
use crate::curation::thresholds::{FractionMethod, Preset, Rule, Thresholds};

/// What the page says about how the decision was made, beside the decision itself.
pub struct Context<'a> {
    pub info: &'a DatasetInfo,
    pub episodes: &'a [EpisodeEntry],
    pub scores_origin: &'a str,
    pub keep_column_ignored: bool,
    pub preset: Preset,
    pub thresholds: &'a Thresholds,
    pub chunking: Chunking,
    /// The command line that made the report.
    pub command: String,
    pub tool: String,
    /// The camera the thumbnails come from; None when the dataset has none.
    pub camera: Option<&'a str>,
    pub strips: &'a [Strip],
    /// Removed runs in the dataset (the strips show the first few).
    pub runs_total: usize,
}

const STYLE: &str = r#"
:root { --ink: #212529; --muted: #6c757d; --line: #dee2e6; --soft: #f8f9fa; --accent: #c2255c; }
* { box-sizing: border-box; }
body { margin: 0; background: #f1f3f5; color: var(--ink);
  font: 14px/1.45 "DejaVu Sans", "Liberation Sans", system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; }
main { max-width: 1180px; margin: 0 auto; padding: 28px 28px 48px; }
header h1 { font-size: 22px; margin: 0 0 4px; letter-spacing: -0.01em; }
header .sub { color: var(--muted); margin: 0; word-break: break-all; }
section { background: #fff; border: 1px solid var(--line); border-radius: 8px; padding: 18px 22px 20px; margin-top: 18px; }
h2 { font-size: 16px; margin: 0 0 4px; }
h2 .n { color: var(--muted); font-weight: normal; margin-right: 6px; }
p.lead { color: var(--muted); margin: 0 0 14px; max-width: 900px; }
.cards { display: grid; grid-template-columns: repeat(4, 1fr); gap: 12px; margin-top: 18px; }
.card { background: #fff; border: 1px solid var(--line); border-radius: 8px; padding: 12px 16px; }
.card .v { font-size: 24px; font-weight: 600; font-variant-numeric: tabular-nums; }
.card .l { color: var(--muted); font-size: 12.5px; }
.warn { background: #fff4e6; border: 1px solid #ffc078; color: #8a4b00; border-radius: 8px; padding: 10px 16px; margin-top: 18px; }
table { border-collapse: collapse; width: 100%; font-variant-numeric: tabular-nums; }
th, td { text-align: left; padding: 4px 10px; border-bottom: 1px solid var(--line); vertical-align: top; }
th { font-weight: 600; color: var(--muted); font-size: 12.5px; background: var(--soft); }
th.num { text-align: right; }
.num { text-align: right; white-space: nowrap; }
tr.total td { font-weight: 600; border-top: 2px solid var(--line); }
tr.group td { background: var(--soft); color: var(--muted); font-size: 12.5px; font-weight: 600; padding-top: 8px; }
td.bar { width: 32%; }
.bar span { display: block; height: 10px; border-radius: 2px; min-width: 1px; }
.two { display: grid; grid-template-columns: 1fr 1fr; gap: 22px; align-items: start; }
.settings td:first-child { color: var(--muted); width: 1%; white-space: nowrap; padding-right: 18px; }
.settings td { font-size: 13px; padding-top: 3px; padding-bottom: 3px; }
.settings tr.resolved td { font-weight: 600; color: var(--ink); background: #fff0f6; }
code, .mono { font-family: "DejaVu Sans Mono", "Liberation Mono", ui-monospace, Menlo, monospace; font-size: 12.5px; }
.cmd { background: var(--soft); border: 1px solid var(--line); border-radius: 6px; padding: 8px 12px; margin: 14px 0 0; overflow-x: auto; white-space: pre-wrap; word-break: break-all; }
figure { margin: 0; }
figcaption { color: var(--muted); font-size: 12.5px; margin-top: 4px; }
.legend { display: flex; flex-wrap: wrap; gap: 6px 18px; font-size: 12.5px; color: var(--muted); margin: 2px 0 12px; }
.legend i { display: inline-block; width: 14px; height: 10px; border-radius: 2px; margin-right: 5px; vertical-align: -1px; }
.legend i.line { height: 0; border-top: 2px solid; border-radius: 0; vertical-align: 3px; }
.legend i.dash { height: 0; border-top: 2px dashed; border-radius: 0; vertical-align: 3px; }
.legend i.dot { width: 8px; height: 8px; border-radius: 50%; }
.tl { border-top: 1px solid var(--line); padding: 6px 0 0; }
.tl:first-of-type { border-top: 0; }
.tl .h { font-size: 13px; display: flex; gap: 14px; flex-wrap: wrap; align-items: baseline; }
.tl .h b { font-family: "DejaVu Sans Mono", "Liberation Mono", monospace; font-size: 13px; }
.tl .h span { color: var(--muted); font-size: 12.5px; }
.strips { display: grid; grid-template-columns: repeat(auto-fill, minmax(320px, 1fr)); gap: 12px; }
.strip { border: 1px solid var(--line); border-radius: 6px; padding: 8px 10px; }
.strip .h { font-size: 13px; margin-bottom: 6px; }
.strip .h .m { white-space: nowrap; }
.strip .h b { font-family: "DejaVu Sans Mono", "Liberation Mono", monospace; }
.strip .h .why { display: inline-block; color: #fff; border-radius: 3px; padding: 0 6px; font-size: 11.5px; margin-left: 6px; }
.strip .h .meta { color: var(--muted); font-size: 12px; display: block; margin-top: 2px; }
.frames { display: flex; gap: 6px; }
.frames figure { text-align: center; }
.frames img { display: block; border-radius: 3px; border: 1px solid var(--line); image-rendering: auto; }
.frames figcaption { margin-top: 2px; font-size: 11.5px; }
.empty { color: var(--muted); font-style: italic; }
footer { color: var(--muted); font-size: 12px; margin-top: 18px; text-align: center; }
"#;

/// Groups digits by thousands for reading.
pub fn group(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn pct(part: usize, whole: usize) -> String {
    if whole == 0 {
        return "–".into();
    }
    let p = 100.0 * part as f64 / whole as f64;
    if p > 0.0 && p < 0.1 {
        "<0.1%".into()
    } else {
        format!("{p:.1}%")
    }
}

/// A fraction as a percentage without trailing zeros (0.293 -> "29.3%").
fn frac(f: f64) -> String {
    let s = format!("{:.4}", f * 100.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    format!("{s}%")
}

fn threshold_value(v: Option<f64>) -> String {
    v.map(|t| format!("{t:.4}")).unwrap_or_else(|| "none".into())
}

fn subop_rule(rule: Option<Rule>) -> String {
    match rule {
        None => "off".into(),
        Some(Rule::Absolute(x)) => format!("absolute: remove transitions with m > {x}"),
        Some(Rule::RemoveFraction(f)) => format!(
            "remove the top {} of mixed scores: m > numpy percentile {} of every m",
            frac(f),
            frac(1.0 - f).trim_end_matches('%')
        ),
    }
}

fn dedup_rule(rule: Option<Rule>, method: FractionMethod) -> String {
    match (rule, method) {
        (None, _) => "off".into(),
        (Some(Rule::Absolute(x)), _) => format!("absolute: remove chunks with similarity > {x}"),
        (Some(Rule::RemoveFraction(f)), FractionMethod::Rank) => format!(
            "remove {} of chunks by rank: keep the int({}·N) least similar (ties keep the earlier chunk)",
            frac(f),
            1.0 - f
        ),
        (Some(Rule::RemoveFraction(f)), FractionMethod::Percentile) => format!(
            "remove chunks above numpy percentile {} of the similarities (about {})",
            frac(1.0 - f).trim_end_matches('%'),
            frac(f)
        ),
    }
}

fn preset_name(p: Preset) -> &'static str {
    match p {
        Preset::Robomimic => "robomimic",
        Preset::Oxe => "oxe",
        Preset::Paper => "paper",
    }
}

fn data_row(s: &mut String, class: &str, key: &str, label: &str, value: usize, whole: Option<usize>, color: &str) {
    let share = whole.map(|w| pct(value, w)).unwrap_or_default();
    let width = whole.filter(|w| *w > 0).map(|w| 100.0 * value as f64 / w as f64).unwrap_or(0.0);
    let bar = if whole.is_some() && value > 0 {
        format!(r#"<span style="width:{width:.2}%;background:{color}"></span>"#)
    } else {
        String::new()
    };
    let _ = write!(
        s,
        r#"<tr class="{class}"><td>{}</td><td class="num" data-key="{key}" data-value="{value}">{}</td><td class="num">{share}</td><td class="bar">{bar}</td></tr>"#,
        esc(label),
        group(value)
    );
}

fn deletion_table(c: &Counts) -> String {
    let mut s = String::from(
        r#"<table class="deletions" id="deletions"><thead><tr><th>Transitions</th><th class="num">count</th><th class="num">share of input</th><th></th></tr></thead><tbody>"#,
    );
    let n = c.transitions_in;
    data_row(&mut s, "", "transitions_in", "Transitions in", n, Some(n), "#ced4da");
    data_row(&mut s, "", "transitions_kept", "Kept as training samples", c.transitions_kept, Some(n), svg::SAMPLE);
    data_row(
        &mut s,
        "",
        "removed_suboptimal",
        "Removed: suboptimal only",
        c.removed_suboptimal,
        Some(n),
        svg::SUBOPTIMAL,
    );
    data_row(&mut s, "", "removed_duplicate", "Removed: duplicate only", c.removed_duplicate, Some(n), svg::DUPLICATE);
    data_row(&mut s, "", "removed_both", "Removed: suboptimal and duplicate", c.removed_both, Some(n), svg::BOTH);
    data_row(
        &mut s,
        "",
        "removed_by_keep_mask",
        "Removed: keep mask only",
        c.removed_by_keep_mask,
        Some(n),
        svg::KEEP_MASK,
    );
    data_row(
        &mut s,
        "",
        "removed_by_rule",
        &format!(
            "Removed: rules only (idle {}, static {}, chosen ranges {} frames in all)",
            group(c.rules.trim_idle),
            group(c.rules.drop_static),
            group(c.rules.remove_frames)
        ),
        c.removed_by_rule,
        Some(n),
        svg::RULE,
    );
    data_row(&mut s, "total", "removed_total", "Removed in total", c.removed(), Some(n), svg::THRESHOLD);
    data_row(
        &mut s,
        "",
        "context_frames",
        "Removed but written as history / action-chunk context",
        c.context_frames,
        Some(n),
        svg::CONTEXT,
    );
    data_row(
        &mut s,
        "total",
        "frames_written",
        "Frames written (samples + context)",
        c.frames_written,
        Some(n),
        "#868e96",
    );
    s.push_str(r#"<tr class="group"><td colspan="4">Episodes</td></tr>"#);
    let e = c.episodes_in;
    data_row(&mut s, "", "episodes_in", "Episodes in", e, None, "");
    data_row(&mut s, "", "episodes_out", "Episodes out (one per segment of written frames)", c.episodes_out, None, "");
    data_row(
        &mut s,
        "",
        "episodes_untouched",
        "Episodes with nothing removed",
        c.episodes_untouched,
        Some(e),
        "#ced4da",
    );
    data_row(
        &mut s,
        "",
        "episodes_fully_removed",
        "Episodes removed entirely",
        c.episodes_fully_removed,
        Some(e),
        svg::BOTH,
    );
    s.push_str("</tbody></table>");
    s
}

fn settings_tables(ctx: &Context, c: &Decision) -> String {
    let th = ctx.thresholds;
    let info = ctx.info;
    let row = |s: &mut String, label: &str, value: String| {
        let _ = write!(s, "<tr><td>{}</td><td>{value}</td></tr>", esc(label));
    };
    let mut left = String::from(
        r#"<table class="settings"><thead><tr><th colspan="2">Dataset and scores</th></tr></thead><tbody>"#,
    );
    row(&mut left, "input", format!(r#"<span class="mono">{}</span>"#, esc(&info.path.display().to_string())));
    row(&mut left, "format", esc(&info.format));
    row(&mut left, "episodes", group(ctx.episodes.len()));
    row(&mut left, "transitions", group(c.counts.transitions_in));
    row(
        &mut left,
        "control rate",
        match info.fps {
            Some(f) => format!("{f} Hz <span class=\"empty\">({})</span>", esc(&info.fps_source)),
            None => "unknown".into(),
        },
    );
    row(&mut left, "scores", esc(ctx.scores_origin));
    row(&mut left, "episodes scored", format!("{} of {}", group(c.counts.episodes_scored), group(ctx.episodes.len())));
    if ctx.keep_column_ignored {
        row(&mut left, "keep column", "ignored: decided here from the scores (--use-keep applies it)".into());
    }
    row(
        &mut left,
        "thumbnails camera",
        ctx.camera.map(|k| format!(r#"<span class="mono">{}</span>"#, esc(k))).unwrap_or_else(|| "none".into()),
    );
    left.push_str("</tbody></table>");

    let mut right =
        String::from(r#"<table class="settings"><thead><tr><th colspan="2">Decision</th></tr></thead><tbody>"#);
    row(&mut right, "preset", preset_name(ctx.preset).into());
    row(
        &mut right,
        "alpha",
        format!("{} <span class=\"empty\">weight of the episode mean: m = α·mean(S) + (1 − α)·S</span>", th.alpha),
    );
    row(&mut right, "suboptimality rule", esc(&subop_rule(th.subop)));
    let _ = write!(
        right,
        r#"<tr class="resolved"><td>suboptimality threshold</td><td data-key="subop_threshold" data-value="{}">{}</td></tr>"#,
        c.removal.subop_threshold.map(|v| v.to_string()).unwrap_or_default(),
        threshold_value(c.removal.subop_threshold)
    );
    row(&mut right, "dedup rule", esc(&dedup_rule(th.dedup, th.dedup_method)));
    let dedup_note = match (th.dedup, th.dedup_method) {
        (Some(Rule::RemoveFraction(_)), FractionMethod::Rank) if c.removal.dedup_threshold.is_some() => {
            " <span class=\"empty\">(the lowest removed similarity)</span>"
        }
        _ => "",
    };
    let _ = write!(
        right,
        r#"<tr class="resolved"><td>dedup threshold</td><td data-key="dedup_threshold" data-value="{}">{}{dedup_note}</td></tr>"#,
        c.removal.dedup_threshold.map(|v| v.to_string()).unwrap_or_default(),
        threshold_value(c.removal.dedup_threshold)
    );
    row(&mut right, "percentiles", if th.per_dataset { "per dataset".into() } else { "over every input".into() });
    row(
        &mut right,
        "chunking before removal",
        format!(
            "history H = {}, action chunk K = {}, merge gap {}",
            ctx.chunking.history, ctx.chunking.horizon, ctx.chunking.merge_gap
        ),
    );
    right.push_str("</tbody></table>");
    format!(r#"<div class="two">{left}{right}</div><div class="cmd mono">{}</div>"#, esc(&ctx.command))
}

fn legend(items: &[(&str, &str, &str)]) -> String {
    let mut s = String::from(r#"<div class="legend">"#);
    for (class, color, label) in items {
        let style = if matches!(*class, "line" | "dash") {
            format!("border-color:{color}")
        } else {
            format!("background:{color}")
        };
        let _ = write!(s, r#"<span><i class="{class}" style="{style}"></i>{}</span>"#, esc(label));
    }
    s.push_str("</div>");
    s
}

fn histograms(c: &Decision) -> String {
    let mixed = c.mixed_values();
    let mut s = String::from(r#"<div class="two">"#);
    if mixed.is_empty() {
        s.push_str(
            r#"<figure><p class="empty">No suboptimality scores: nothing is removed as suboptimal.</p></figure>"#,
        );
    } else {
        let removed = mixed.iter().filter(|v| v.1).count();
        let _ = write!(
            s,
            "<figure>{}<figcaption>Mixed suboptimality score m of {} transitions. {} {} above the threshold are removed as suboptimal{}.</figcaption></figure>",
            svg::histogram(&Histogram {
                kind: "subop",
                values: &mixed,
                threshold: c.removal.subop_threshold,
                x_label: "mixed suboptimality score m",
                unit: "transitions",
                removed_color: svg::SUBOPTIMAL,
            }),
            group(mixed.len()),
            group(removed),
            if removed == 1 { "transition" } else { "transitions" },
            if c.removal.subop_threshold.is_none() { " (no threshold: the rule removes nothing)" } else { "" }
        );
    }
    let finite: Vec<(f64, bool)> = c.dedup.iter().copied().filter(|(v, _)| !v.is_nan()).collect();
    let singletons = c.dedup.len() - finite.len();
    if c.dedup.is_empty() {
        s.push_str(r#"<figure><p class="empty">No dedup similarities: nothing is removed as duplicate.</p></figure>"#);
    } else {
        let flagged = c.dedup.iter().filter(|v| v.1).count();
        let _ = write!(
            s,
            "<figure>{}<figcaption>Dedup similarity of {} chunks (largest cosine similarity to an earlier chunk of its cluster). {} flagged {} removed as duplicate, every frame of {}.{}</figcaption></figure>",
            svg::histogram(&Histogram {
                kind: "dedup",
                values: &finite,
                threshold: c.removal.dedup_threshold,
                x_label: "dedup similarity (max cosine to an earlier chunk)",
                unit: "chunks",
                removed_color: svg::DUPLICATE,
            }),
            group(c.dedup.len()),
            group(flagged),
            if flagged == 1 { "chunk is" } else { "chunks are" },
            if flagged == 1 { "it" } else { "them" },
            if singletons > 0 {
                format!(" {} singleton {} (no similarity) count as 0, are kept and are not drawn.", group(singletons), if singletons == 1 { "chunk" } else { "chunks" })
            } else {
                String::new()
            }
        );
    }
    s.push_str("</div>");
    s
}

fn timelines(ctx: &Context, c: &Decision) -> String {
    let shown = c.timeline_episodes(MAX_TIMELINES);
    // One score axis for every timeline, so episodes compare at a glance.
    let values = shown.iter().filter_map(|&i| c.mixed[i].as_ref()).flatten().copied();
    let (mut lo, mut hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if let Some(t) = c.removal.subop_threshold {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (0.0, 1.0);
    }
    lo = lo.min(0.0);
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    hi += (hi - lo) * 0.06;

    let mut s = String::new();
    let n = ctx.episodes.len();
    let _ = write!(
        s,
        r#"<p class="lead">{}. The line is the mixed score m per frame on one axis for every episode, the dashed line the suboptimality threshold; shading marks removed frames by reason. The strip below each plot is what prune writes: samples, context frames (also dots on the line), and gaps where frames are dropped, each gap a cut between output episodes.</p>"#,
        if n <= MAX_TIMELINES {
            format!("Every episode ({n}), in dataset order")
        } else {
            format!("The {MAX_TIMELINES} of {} episodes with the most removed frames, most first", group(n))
        }
    );
    s.push_str(&legend(&[
        ("line", "#212529", "mixed score m"),
        ("dash", svg::THRESHOLD, "threshold"),
        ("", svg::SUBOPTIMAL, "removed: suboptimal"),
        ("", svg::DUPLICATE, "removed: duplicate"),
        ("", svg::BOTH, "removed: both"),
        ("", svg::KEEP_MASK, "removed: keep mask"),
        ("", svg::RULE, "removed: rule"),
        ("", svg::SAMPLE, "written: sample"),
        ("dot", svg::CONTEXT, "written: context"),
    ]));
    for &i in &shown {
        let removed = &c.removal.removed[i];
        let count = |bit: u8| removed.iter().filter(|r| **r & bit != 0).count();
        let total = c.removed_in(i);
        let context = c.roles[i].iter().filter(|r| **r == Some(scizor_episode::FrameRole::Context)).count();
        let mut reasons = Vec::new();
        for &(bit, _, name) in &REASONS {
            let k = count(bit);
            if k > 0 {
                reasons.push(format!("{} {name}", group(k)));
            }
        }
        let segments = c.plan[i].len();
        let _ = write!(
            s,
            r#"<div class="tl"><div class="h"><b>{}</b><span>{} frames</span><span>{} removed{}</span><span>{} context</span><span>{} {} out</span></div>{}</div>"#,
            esc(&ctx.episodes[i].key),
            group(removed.len()),
            group(total),
            if reasons.is_empty() { String::new() } else { format!(" ({})", reasons.join(", ")) },
            group(context),
            segments,
            if segments == 1 { "episode" } else { "episodes" },
            svg::timeline(&Timeline {
                key: &ctx.episodes[i].key,
                mixed: c.mixed[i].as_deref(),
                removed,
                roles: &c.roles[i],
                threshold: c.removal.subop_threshold,
                y_range: (lo, hi),
            })
        );
    }
    s
}

fn thumbnails(ctx: &Context, c: &Decision) -> String {
    let mut s = String::new();
    let Some(camera) = ctx.camera else {
        s.push_str(
            r#"<p class="empty">This dataset has no camera (no raw image feature), so there are no thumbnails.</p>"#,
        );
        return s;
    };
    if ctx.runs_total == 0 {
        s.push_str(r#"<p class="empty">Nothing is removed.</p>"#);
        return s;
    }
    let _ = write!(
        s,
        r#"<p class="lead">{} removed {} (maximal runs of removed frames) in dataset order: first, middle and last frame from <code>{}</code>, as stored.</p><div class="strips">"#,
        if ctx.strips.len() < ctx.runs_total {
            format!("The first {} of {}", ctx.strips.len(), group(ctx.runs_total))
        } else {
            format!("All {}", ctx.strips.len())
        },
        if ctx.runs_total == 1 { "segment" } else { "segments" },
        esc(camera)
    );
    let b64 = base64::engine::general_purpose::STANDARD;
    for strip in ctx.strips {
        let run = &strip.run;
        let score = c.mixed[run.episode].as_ref().map(|m| {
            let part = &m[run.start..run.end];
            let (lo, hi) = part.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
            format!(r#" · <span class="m">m {lo:.3}–{hi:.3}</span>"#)
        });
        let _ = write!(
            s,
            r#"<div class="strip" data-episode="{}" data-start="{}" data-end="{}"><div class="h"><b>{}</b> {}<span class="why" style="background:{}">{}</span><span class="meta">{} removed · {} context{}</span></div><div class="frames">"#,
            esc(&ctx.episodes[run.episode].key),
            run.start,
            run.end,
            esc(&ctx.episodes[run.episode].key),
            if run.len() == 1 {
                format!("frame {}", run.start)
            } else {
                format!("frames {}–{}", run.start, run.end - 1)
            },
            svg::reason_color(run.reasons),
            reason_label(run.reasons),
            if run.len() == 1 { "1 frame".to_string() } else { format!("{} frames", group(run.len())) },
            group(run.context),
            score.unwrap_or_default()
        );
        for t in &strip.frames {
            let _ = write!(
                s,
                r#"<figure><img class="thumb" alt="{} frame {}" width="{}" height="{}" src="data:image/png;base64,{}"><figcaption>frame {}</figcaption></figure>"#,
                esc(&ctx.episodes[run.episode].key),
                t.frame,
                t.width,
                t.height,
                b64.encode(&t.png),
                t.frame
            );
        }
        s.push_str("</div></div>");
    }
    s.push_str("</div>");
    s
}

/// The whole page.
pub fn render(ctx: &Context, c: &Decision) -> String {
    let k = &c.counts;
    let name = if ctx.info.name.is_empty() {
        ctx.info.path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    } else {
        ctx.info.name.clone()
    };
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1"><meta name="generator" content="{}"><title>Decision report: {}</title><style>{STYLE}</style></head><body><main>"#,
        esc(&ctx.tool),
        esc(&name)
    );
    let _ = write!(
        s,
        r#"<header><h1>Decision report: {}</h1><p class="sub">{} · {} episodes · {} transitions · scores: {}</p></header>"#,
        esc(&name),
        esc(&ctx.info.path.display().to_string()),
        group(k.episodes_in),
        group(k.transitions_in),
        esc(ctx.scores_origin)
    );
    let _ = write!(
        s,
        r#"<div class="cards"><div class="card"><div class="v">{}</div><div class="l">kept of {} transitions</div></div><div class="card"><div class="v">{}</div><div class="l">removed ({} suboptimal, {} duplicate)</div></div><div class="card"><div class="v">{}</div><div class="l">context frames written (H {}, K {})</div></div><div class="card"><div class="v">{} → {}</div><div class="l">episodes in → out</div></div></div>"#,
        pct(k.transitions_kept, k.transitions_in),
        group(k.transitions_in),
        group(k.removed()),
        group(k.removed_suboptimal + k.removed_both),
        group(k.removed_duplicate + k.removed_both),
        group(k.context_frames),
        ctx.chunking.history,
        ctx.chunking.horizon,
        group(k.episodes_in),
        group(k.episodes_out)
    );
    if k.frames_written == 0 {
        s.push_str(r#"<div class="warn"><b>These thresholds remove every transition.</b> prune stops with an error instead of writing an empty dataset.</div>"#);
    }
    let _ = write!(
        s,
        r#"<section id="settings"><h2><span class="n">1</span>Settings</h2><p class="lead">The options of this report and the numbers the threshold rules resolved to; prune with the same options makes exactly this decision.</p>{}</section>"#,
        settings_tables(ctx, c)
    );
    let _ = write!(
        s,
        r#"<section id="removal"><h2><span class="n">2</span>What is removed</h2><p class="lead">Each transition counts once: removed as suboptimal only, as duplicate only, as both, or by an imported keep mask only. Chunking before removal writes removed frames that a kept sample needs as history or action chunk, as context.</p>{}</section>"#,
        deletion_table(k)
    );
    let _ = write!(
        s,
        r#"<section id="distributions"><h2><span class="n">3</span>Score distributions</h2><p class="lead">Kept values in gray, removed ones stacked in color; the dashed line is the threshold the rule resolved to.</p>{}</section>"#,
        histograms(c)
    );
    let _ = write!(
        s,
        r#"<section id="timelines"><h2><span class="n">4</span>Episode timelines</h2>{}</section>"#,
        timelines(ctx, c)
    );
    let _ = write!(
        s,
        r#"<section id="segments"><h2><span class="n">5</span>Removed segments</h2>{}</section>"#,
        thumbnails(ctx, c)
    );
    let _ = writeln!(s, "<footer>{}</footer></main></body></html>", esc(&ctx.tool));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_well() {
        assert_eq!(group(0), "0");
        assert_eq!(group(557), "557");
        assert_eq!(group(1234567), "1,234,567");
        assert_eq!(pct(1, 2000), "<0.1%");
        assert_eq!(pct(163, 557), "29.3%");
        assert_eq!(frac(0.293), "29.3%");
        assert_eq!(frac(0.003), "0.3%");
        assert!(subop_rule(Some(Rule::RemoveFraction(0.293))).contains("percentile 70.7"));
        assert!(dedup_rule(Some(Rule::RemoveFraction(0.045)), FractionMethod::Percentile).contains("percentile 95.5"));
    }

    #[test]
    fn the_deletion_table_carries_exact_values() {
        let counts = Counts {
            transitions_in: 1500,
            transitions_kept: 1000,
            removed_suboptimal: 500,
            episodes_in: 3,
            ..Default::default()
        };
        let html = deletion_table(&counts);
        assert!(html.contains(r#"data-key="transitions_in" data-value="1500">1,500<"#));
        assert!(html.contains(r#"data-key="removed_total" data-value="500">500<"#));
    }
}
