//! The figures of the report as inline SVG: histograms with the threshold drawn as a line,
//! and per-episode score timelines with the removed ranges shaded.
//!
//! Everything is drawn in a fixed viewBox and scaled by the page, text included, so the
//! figures look the same in every browser; `<title>` children give hover details without
//! any script.

use std::fmt::Write;

use scizor_episode::FrameRole;

use crate::curation::decision::{REMOVED_BY_KEEP_MASK, REMOVED_BY_RULE, REMOVED_DUPLICATE, REMOVED_SUBOPTIMAL};

/// Kept transitions / chunks in the histograms.
pub const KEPT: &str = "#adb5bd";
/// Removed as suboptimal only.
pub const SUBOPTIMAL: &str = "#f08c00";
/// Removed as duplicate only.
pub const DUPLICATE: &str = "#7048e8";
/// Removed as both.
pub const BOTH: &str = "#e03131";
/// Removed by an imported keep mask only.
pub const KEEP_MASK: &str = "#495057";
/// Removed by a rule only (idle, static, a chosen range).
pub const RULE: &str = "#0c8599";
/// The threshold lines.
pub const THRESHOLD: &str = "#c2255c";
/// Written frames in the output strip of a timeline.
pub const SAMPLE: &str = "#2f9e44";
pub const CONTEXT: &str = "#1c7ed6";
/// The score line.
const LINE: &str = "#212529";
const AXIS: &str = "#868e96";
const GRID: &str = "#e9ecef";
const TEXT: &str = "#495057";

/// The shade of a removal reason (bits of `plan::REMOVED_*`).
pub fn reason_color(reasons: u8) -> &'static str {
    let subop = reasons & REMOVED_SUBOPTIMAL != 0;
    let dup = reasons & REMOVED_DUPLICATE != 0;
    match (subop, dup) {
        (true, true) => BOTH,
        (true, false) => SUBOPTIMAL,
        (false, true) => DUPLICATE,
        (false, false) if reasons & REMOVED_BY_KEEP_MASK != 0 => KEEP_MASK,
        (false, false) if reasons & REMOVED_BY_RULE != 0 => RULE,
        _ => KEPT,
    }
}

/// Escapes text for HTML and SVG content and attribute values.
pub fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// About `target` round tick values covering [lo, hi] (steps of 1, 2 or 5 times a power of
/// ten) and the number of decimals that shows them.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, usize) {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return (vec![lo], 2);
    }
    let raw = span / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let step = magnitude
        * match raw / magnitude {
            n if n < 1.5 => 1.0,
            n if n < 3.0 => 2.0,
            n if n < 7.0 => 5.0,
            _ => 10.0,
        };
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let mut ticks = Vec::new();
    let mut v = (lo / step).ceil() * step;
    while v <= hi + step * 1e-9 {
        // -0.0 prints as "-0"
        ticks.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
        v += step;
    }
    (ticks, decimals)
}

/// A number for a label: `decimals` places, no "-0".
fn num(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// A histogram to draw: values with whether each was removed, stacked kept / removed.
pub struct Histogram<'a> {
    /// `data-kind` of the SVG (`subop`, `dedup`).
    pub kind: &'a str,
    pub values: &'a [(f64, bool)],
    pub threshold: Option<f64>,
    pub x_label: &'a str,
    /// What one value is (`transitions`, `chunks`).
    pub unit: &'a str,
    pub removed_color: &'a str,
}

/// Bin counts of `values` over [lo, hi]: (kept, removed) per bin.
pub fn bin(values: &[(f64, bool)], lo: f64, hi: f64, bins: usize) -> Vec<(usize, usize)> {
    let mut counts = vec![(0usize, 0usize); bins];
    let width = hi - lo;
    for (v, removed) in values {
        let b = if width > 0.0 { (((v - lo) / width) * bins as f64).floor().max(0.0) as usize } else { 0 };
        let b = b.min(bins - 1);
        if *removed {
            counts[b].1 += 1;
        } else {
            counts[b].0 += 1;
        }
    }
    counts
}

pub fn histogram(h: &Histogram) -> String {
    const W: f64 = 560.0;
    const H: f64 = 250.0;
    let (left, right, top, bottom) = (52.0, 14.0, 30.0, 46.0);
    let (pw, ph) = (W - left - right, H - top - bottom);
    let finite: Vec<(f64, bool)> = h.values.iter().copied().filter(|(v, _)| v.is_finite()).collect();
    let mut lo = finite.iter().map(|v| v.0).fold(f64::INFINITY, f64::min);
    let mut hi = finite.iter().map(|v| v.0).fold(f64::NEG_INFINITY, f64::max);
    if let Some(t) = h.threshold.filter(|t| t.is_finite()) {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        (lo, hi) = (lo - 0.5, hi + 0.5);
    }
    let pad = (hi - lo) * 0.02;
    let (lo, hi) = (lo - pad, hi + pad);
    let bins = ((finite.len() as f64).sqrt() * 2.0).round().clamp(10.0, 48.0) as usize;
    let counts = bin(&finite, lo, hi, bins);
    let max_count = counts.iter().map(|(k, r)| k + r).max().unwrap_or(0).max(1);
    // Headroom above the tallest bar, so it never touches the threshold label.
    let (yticks, _) = nice_ticks(0.0, max_count as f64 * 1.08, 4);
    let ymax = yticks.last().copied().unwrap_or(1.0).max(max_count as f64 * 1.08);
    let x = |v: f64| left + (v - lo) / (hi - lo) * pw;
    let y = |c: f64| top + ph - c / ymax * ph;

    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="histogram" data-kind="{}" viewBox="0 0 {W} {H}" width="100%" role="img" xmlns="http://www.w3.org/2000/svg" font-family="inherit" font-size="11">"#,
        esc(h.kind)
    );
    let _ = write!(s, r#"<title>{} histogram</title>"#, esc(h.x_label));
    for t in &yticks {
        let yy = y(*t);
        let _ = write!(
            s,
            r#"<line x1="{left}" x2="{:.1}" y1="{yy:.1}" y2="{yy:.1}" stroke="{GRID}"/><text x="{:.1}" y="{:.1}" text-anchor="end" fill="{TEXT}">{}</text>"#,
            left + pw,
            left - 6.0,
            yy + 3.5,
            num(*t, 0)
        );
    }
    let bw = pw / bins as f64;
    for (i, (kept, removed)) in counts.iter().enumerate() {
        if kept + removed == 0 {
            continue;
        }
        let (b_lo, b_hi) = (lo + (hi - lo) * i as f64 / bins as f64, lo + (hi - lo) * (i + 1) as f64 / bins as f64);
        let bx = left + i as f64 * bw + 0.5;
        let tip = format!("{} to {}: {} {}, {removed} removed", num(b_lo, 4), num(b_hi, 4), kept + removed, h.unit);
        let _ = write!(s, "<g><title>{}</title>", esc(&tip));
        if *kept > 0 {
            let (y0, y1) = (y(0.0), y(*kept as f64));
            let _ = write!(
                s,
                r#"<rect x="{bx:.1}" y="{y1:.1}" width="{:.1}" height="{:.1}" fill="{KEPT}"/>"#,
                (bw - 1.0).max(0.5),
                y0 - y1
            );
        }
        if *removed > 0 {
            let (y0, y1) = (y(*kept as f64), y((kept + removed) as f64));
            let _ = write!(
                s,
                r#"<rect x="{bx:.1}" y="{y1:.1}" width="{:.1}" height="{:.1}" fill="{}"/>"#,
                (bw - 1.0).max(0.5),
                y0 - y1,
                h.removed_color
            );
        }
        s.push_str("</g>");
    }
    // Axes.
    let _ = write!(
        s,
        r#"<line x1="{left}" x2="{:.1}" y1="{:.1}" y2="{:.1}" stroke="{AXIS}"/>"#,
        left + pw,
        top + ph,
        top + ph
    );
    let (xticks, decimals) = nice_ticks(lo, hi, 6);
    for t in &xticks {
        let xx = x(*t);
        let _ = write!(
            s,
            r#"<line x1="{xx:.1}" x2="{xx:.1}" y1="{:.1}" y2="{:.1}" stroke="{AXIS}"/><text x="{xx:.1}" y="{:.1}" text-anchor="middle" fill="{TEXT}">{}</text>"#,
            top + ph,
            top + ph + 4.0,
            top + ph + 16.0,
            num(*t, decimals)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" fill="{TEXT}">{}</text>"#,
        left + pw / 2.0,
        H - 8.0,
        esc(h.x_label)
    );
    let _ = write!(
        s,
        r#"<text transform="translate(14 {:.1}) rotate(-90)" text-anchor="middle" fill="{TEXT}">{}</text>"#,
        top + ph / 2.0,
        esc(h.unit)
    );
    if let Some(t) = h.threshold.filter(|t| t.is_finite()) {
        let xx = x(t);
        let anchor = if xx > left + pw * 0.7 { "end" } else { "start" };
        let dx = if anchor == "end" { -4.0 } else { 4.0 };
        let _ = write!(
            s,
            r#"<g class="threshold"><title>threshold {}</title><line x1="{xx:.1}" x2="{xx:.1}" y1="{:.1}" y2="{:.1}" stroke="{THRESHOLD}" stroke-width="1.6" stroke-dasharray="5 3"/><text x="{:.1}" y="{:.1}" text-anchor="{anchor}" fill="{THRESHOLD}" font-weight="600">threshold {}</text></g>"#,
            t,
            top - 8.0,
            top + ph,
            xx + dx,
            top - 4.0,
            num(t, 4)
        );
    }
    s.push_str("</svg>");
    s
}

/// One episode's timeline.
pub struct Timeline<'a> {
    pub key: &'a str,
    /// Mixed suboptimality score per frame.
    pub mixed: Option<&'a [f64]>,
    /// Per frame: 0 kept, else REMOVED_* bits.
    pub removed: &'a [u8],
    /// Per frame: the written role, None when dropped.
    pub roles: &'a [Option<FrameRole>],
    pub threshold: Option<f64>,
    /// The score axis, shared by every timeline of the page so they compare.
    pub y_range: (f64, f64),
}

/// Maximal runs of equal values: (start, end, value).
fn runs<T: PartialEq + Copy>(values: &[T]) -> Vec<(usize, usize, T)> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=values.len() {
        if i == values.len() || values[i] != values[start] {
            if start < values.len() {
                out.push((start, i, values[start]));
            }
            start = i;
        }
    }
    out
}

pub fn timeline(t: &Timeline) -> String {
    const W: f64 = 1100.0;
    const H: f64 = 104.0;
    let (left, right, top) = (48.0, 10.0, 6.0);
    let ph = 64.0;
    let strip_y = top + ph + 5.0;
    let strip_h = 7.0;
    let pw = W - left - right;
    let len = t.removed.len().max(1);
    let x = |f: f64| left + f / len as f64 * pw;
    let (lo, hi) = t.y_range;
    let y = |v: f64| top + ph - (v - lo) / (hi - lo) * ph;

    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="timeline" data-episode="{}" viewBox="0 0 {W} {H}" width="100%" role="img" xmlns="http://www.w3.org/2000/svg" font-family="inherit" font-size="11">"#,
        esc(t.key)
    );
    let _ = write!(s, "<title>{}: mixed suboptimality score per frame</title>", esc(t.key));
    let _ = write!(s, r##"<rect x="{left}" y="{top}" width="{pw:.1}" height="{ph}" fill="#fff" stroke="{GRID}"/>"##);
    // Shaded removed ranges, one shade per reason.
    for (start, end, reasons) in runs(t.removed) {
        if reasons == 0 {
            continue;
        }
        let tip = format!("frames {start}-{}: removed ({})", end - 1, super::reason_label(reasons));
        let _ = write!(
            s,
            r#"<rect class="removed" data-start="{start}" data-end="{end}" x="{:.2}" y="{top}" width="{:.2}" height="{ph}" fill="{}" fill-opacity="0.22"><title>{}</title></rect>"#,
            x(start as f64),
            (x(end as f64) - x(start as f64)).max(0.6),
            reason_color(reasons),
            esc(&tip)
        );
    }
    // Score axis.
    let (yticks, decimals) = nice_ticks(lo, hi, 3);
    for v in &yticks {
        let yy = y(*v);
        let _ = write!(
            s,
            r#"<line x1="{left}" x2="{:.1}" y1="{yy:.1}" y2="{yy:.1}" stroke="{GRID}" stroke-dasharray="2 3"/><text x="{:.1}" y="{:.1}" text-anchor="end" fill="{TEXT}">{}</text>"#,
            left + pw,
            left - 6.0,
            yy + 3.5,
            num(*v, decimals)
        );
    }
    if let Some(thr) = t.threshold.filter(|v| v.is_finite() && (lo..=hi).contains(v)) {
        let yy = y(thr);
        let _ = write!(
            s,
            r#"<line class="threshold" x1="{left}" x2="{:.1}" y1="{yy:.1}" y2="{yy:.1}" stroke="{THRESHOLD}" stroke-width="1.2" stroke-dasharray="5 3"><title>threshold {thr}</title></line>"#,
            left + pw
        );
    }
    match t.mixed {
        Some(m) if !m.is_empty() => {
            let mut points = String::new();
            for (f, v) in decimate(m, 2 * pw as usize) {
                let _ = write!(points, "{:.1},{:.1} ", x(f + 0.5), y(v));
            }
            let _ = write!(
                s,
                r#"<polyline class="score" points="{}" fill="none" stroke="{LINE}" stroke-width="1.4" stroke-linejoin="round"/>"#,
                points.trim_end()
            );
            // Context frames on the line.
            if m.len() <= 2000 {
                for (f, r) in t.roles.iter().enumerate() {
                    if *r == Some(FrameRole::Context) {
                        let _ = write!(
                            s,
                            r#"<circle class="context" cx="{:.1}" cy="{:.1}" r="2.2" fill="{CONTEXT}"><title>frame {f}: context</title></circle>"#,
                            x(f as f64 + 0.5),
                            y(m[f])
                        );
                    }
                }
            }
        }
        _ => {
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" fill="{TEXT}">no suboptimality scores for this episode</text>"#,
                left + pw / 2.0,
                top + ph / 2.0 + 4.0
            );
        }
    }
    // What is written: samples, context, gaps where frames are dropped.
    let _ = write!(s, r#"<rect x="{left}" y="{strip_y}" width="{pw:.1}" height="{strip_h}" fill="{GRID}"/>"#);
    for (start, end, role) in runs(t.roles) {
        let (class, color) = match role {
            Some(FrameRole::Sample) => ("sample", SAMPLE),
            Some(FrameRole::Context) => ("context", CONTEXT),
            Some(FrameRole::Removed) => ("removed", KEEP_MASK),
            None => continue,
        };
        let _ = write!(
            s,
            r#"<rect class="written {class}" x="{:.2}" y="{strip_y}" width="{:.2}" height="{strip_h}" fill="{color}"><title>frames {start}-{}: written as {class}</title></rect>"#,
            x(start as f64),
            (x(end as f64) - x(start as f64)).max(0.6),
            end - 1
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="end" fill="{TEXT}" font-size="9">out</text>"#,
        left - 6.0,
        strip_y + strip_h - 0.5
    );
    // Frame axis.
    let (xticks, _) = nice_ticks(0.0, len as f64, 10);
    for f in xticks {
        let xx = x(f);
        let _ = write!(
            s,
            r#"<line x1="{xx:.1}" x2="{xx:.1}" y1="{:.1}" y2="{:.1}" stroke="{AXIS}"/><text x="{xx:.1}" y="{:.1}" text-anchor="middle" fill="{TEXT}">{}</text>"#,
            strip_y + strip_h,
            strip_y + strip_h + 4.0,
            strip_y + strip_h + 16.0,
            num(f, 0)
        );
    }
    s.push_str("</svg>");
    s
}

/// The line's points (frame, value); long episodes keep each bucket's minimum and maximum,
/// so spikes stay visible at a bounded size.
fn decimate(values: &[f64], max_points: usize) -> Vec<(f64, f64)> {
    if values.len() <= max_points.max(2) {
        return values.iter().enumerate().map(|(f, v)| (f as f64, *v)).collect();
    }
    let buckets = (max_points / 2).max(1);
    let mut out = Vec::with_capacity(buckets * 2);
    for b in 0..buckets {
        let (start, end) =
            (b * values.len() / buckets, ((b + 1) * values.len() / buckets).max(b * values.len() / buckets + 1));
        let slice = &values[start..end.min(values.len())];
        let (mut imin, mut imax) = (0, 0);
        for (i, v) in slice.iter().enumerate() {
            if *v < slice[imin] {
                imin = i;
            }
            if *v > slice[imax] {
                imax = i;
            }
        }
        let (a, c) = if imin <= imax { (imin, imax) } else { (imax, imin) };
        out.push(((start + a) as f64, slice[a]));
        if c != a {
            out.push(((start + c) as f64, slice[c]));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        let (t, d) = nice_ticks(0.0, 1.0, 5);
        assert_eq!(t, vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
        assert_eq!(d, 1);
        let (t, d) = nice_ticks(0.0, 57.0, 10);
        assert_eq!((t.first().copied(), t.last().copied(), d), (Some(0.0), Some(55.0), 0));
        assert_eq!(num(-0.0001, 2), "0.00");
    }

    #[test]
    fn histogram_bins_split_kept_and_removed() {
        let values = [(0.0, false), (0.05, false), (0.95, true), (1.0, true), (0.5, false)];
        let counts = bin(&values, 0.0, 1.0, 10);
        assert_eq!(counts[0], (2, 0));
        assert_eq!(counts[5], (1, 0));
        assert_eq!(counts[9], (0, 2), "the maximum lands in the last bin");
        let svg = histogram(&Histogram {
            kind: "subop",
            values: &values,
            threshold: Some(0.9),
            x_label: "score <m>",
            unit: "transitions",
            removed_color: SUBOPTIMAL,
        });
        assert!(svg.starts_with("<svg class=\"histogram\" data-kind=\"subop\""));
        assert!(svg.contains("threshold 0.9000") && svg.contains("score &lt;m&gt;"));
    }

    #[test]
    fn timelines_shade_removed_runs_and_mark_context() {
        use FrameRole::*;
        let removed = [0, 1, 1, 0, 2, 2];
        let roles = [Some(Sample), None, Some(Context), Some(Sample), None, None];
        let svg = timeline(&Timeline {
            key: "demo_<0>",
            mixed: Some(&[0.1, 0.9, 0.8, 0.2, 0.3, 0.3]),
            removed: &removed,
            roles: &roles,
            threshold: Some(0.5),
            y_range: (0.0, 1.0),
        });
        assert_eq!(svg.matches("<rect class=\"removed\"").count(), 2);
        assert_eq!(svg.matches("<circle class=\"context\"").count(), 1);
        assert!(svg.contains("data-episode=\"demo_&lt;0&gt;\""));
        assert!(svg.contains("removed (suboptimal)") && svg.contains("removed (duplicate)"));
        assert_eq!(runs(&[1, 1, 2]), vec![(0, 2, 1), (2, 3, 2)]);
    }

    #[test]
    fn long_lines_are_decimated_keeping_extremes() {
        let mut values = vec![0.0; 10_000];
        values[5_000] = 9.0;
        let points = decimate(&values, 1_000);
        assert!(points.len() <= 1_000);
        assert!(points.iter().any(|p| p.1 == 9.0));
    }
}
