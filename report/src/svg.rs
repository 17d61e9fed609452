//! A small SVG writer: just what the report's figures need (lines, bands, rectangles, text),
//! written by hand so that the figures need no fonts at generation time. Text is emitted as
//! `<text font-family="sans-serif">` and laid out by the browser (`text-anchor`), so labels
//! are centred and right-aligned exactly whatever font the reader has.

use std::fmt::Write;

use super::fmt::escape;

/// An SVG document being written. Coordinates are in CSS pixels, y down.
pub struct Svg {
    width: f64,
    height: f64,
    body: String,
}

/// Horizontal anchor of a text.
#[derive(Clone, Copy)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

impl Anchor {
    fn as_str(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

/// Formats a coordinate compactly (two decimals, no trailing zeros).
pub fn coord(x: f64) -> String {
    if !x.is_finite() {
        return "0".into();
    }
    let s = format!("{:.2}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// A coordinate in tenths of a pixel, rounded (0 for a non-finite one, as [`coord`]).
pub fn to_tenths(x: f64) -> i64 {
    if x.is_finite() {
        (x * 10.0).round() as i64
    } else {
        0
    }
}

/// Tenths of a pixel written as pixels: `123` is `12.3`, `-5` is `-0.5`, `40` is `4`.
pub fn tenths(t: i64) -> String {
    let (sign, a) = (if t < 0 { "-" } else { "" }, t.unsigned_abs());
    if a % 10 == 0 {
        format!("{sign}{}", a / 10)
    } else {
        format!("{sign}{}.{}", a / 10, a % 10)
    }
}

/// Path data in relative commands on an integer grid, for figures of many points (the SEM
/// bands): each polygon starts with a move relative to where the previous one started, and
/// each point is relative to the one before, so most numbers are one or two digits. The
/// caller scales the grid to pixels with the path's `transform`.
#[derive(Default)]
pub struct RelPath {
    pub d: String,
    /// Where the last polygon started (where `z` leaves the pen).
    at: (i64, i64),
}

impl RelPath {
    /// The open line through `points`.
    pub fn line(&mut self, points: &[(i64, i64)]) {
        self.points(points);
        if let Some(&last) = points.last() {
            self.at = last;
        }
    }

    /// The closed polygon through `points`.
    pub fn polygon(&mut self, points: &[(i64, i64)]) {
        self.points(points);
        if let Some(&first) = points.first() {
            self.d.push('z');
            self.at = first;
        }
    }

    /// A move to the first point, relative to the pen, and lines through the others.
    fn points(&mut self, points: &[(i64, i64)]) {
        let Some(&(x0, y0)) = points.first() else {
            return;
        };
        let _ = write!(self.d, "m{} {}", x0 - self.at.0, y0 - self.at.1);
        let mut prev = (x0, y0);
        for (k, &(x, y)) in points.iter().enumerate().skip(1) {
            let _ = write!(
                self.d,
                "{}{} {}",
                if k == 1 { "l" } else { " " },
                x - prev.0,
                y - prev.1
            );
            prev = (x, y);
        }
    }
}

impl Svg {
    pub fn new(width: f64, height: f64) -> Svg {
        Svg {
            width,
            height,
            body: String::new(),
        }
    }

    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, style: &str) {
        let _ = writeln!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}" {style}/>"#,
            coord(x),
            coord(y),
            coord(w.max(0.0)),
            coord(h.max(0.0))
        );
    }

    /// A rectangle with a tooltip.
    pub fn rect_titled(&mut self, x: f64, y: f64, w: f64, h: f64, style: &str, title: &str) {
        let _ = writeln!(
            self.body,
            r#"<rect x="{}" y="{}" width="{}" height="{}" {style}><title>{}</title></rect>"#,
            coord(x),
            coord(y),
            coord(w.max(0.0)),
            coord(h.max(0.0)),
            escape(title)
        );
    }

    pub fn line(&mut self, x1: f64, y1: f64, x2: f64, y2: f64, style: &str) {
        let _ = writeln!(
            self.body,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" {style}/>"#,
            coord(x1),
            coord(y1),
            coord(x2),
            coord(y2)
        );
    }

    /// A line through `points`, at a tenth of a pixel (a twentieth at most off: no eye sees
    /// it, and the figures of a large sweep are a third smaller than at a hundredth).
    pub fn polyline(&mut self, points: &[(f64, f64)], style: &str) {
        if points.is_empty() {
            return;
        }
        let pts: Vec<String> = points
            .iter()
            .map(|&(x, y)| format!("{},{}", tenths(to_tenths(x)), tenths(to_tenths(y))))
            .collect();
        let _ = writeln!(
            self.body,
            r#"<polyline points="{}" fill="none" {style}/>"#,
            pts.join(" ")
        );
    }

    /// An image (a `data:` URI keeps the page self-contained) stretched over the box.
    pub fn image(&mut self, x: f64, y: f64, w: f64, h: f64, href: &str) {
        let _ = writeln!(
            self.body,
            r#"<image x="{}" y="{}" width="{}" height="{}" preserveAspectRatio="none" href="{}"/>"#,
            coord(x),
            coord(y),
            coord(w.max(0.0)),
            coord(h.max(0.0)),
            escape(href)
        );
    }

    pub fn path(&mut self, d: &str, style: &str) {
        if d.is_empty() {
            return;
        }
        let _ = writeln!(self.body, r#"<path d="{d}" {style}/>"#);
    }

    pub fn circle(&mut self, x: f64, y: f64, r: f64, style: &str, title: Option<&str>) {
        match title {
            Some(t) => {
                let _ = writeln!(
                    self.body,
                    r#"<circle cx="{}" cy="{}" r="{}" {style}><title>{}</title></circle>"#,
                    coord(x),
                    coord(y),
                    coord(r),
                    escape(t)
                );
            }
            None => {
                let _ = writeln!(
                    self.body,
                    r#"<circle cx="{}" cy="{}" r="{}" {style}/>"#,
                    coord(x),
                    coord(y),
                    coord(r)
                );
            }
        }
    }

    /// A text label; `text` is escaped here.
    pub fn text(&mut self, x: f64, y: f64, text: &str, size: f64, anchor: Anchor, extra: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{}" y="{}" font-size="{}" text-anchor="{}" {extra}>{}</text>"#,
            coord(x),
            coord(y),
            coord(size),
            anchor.as_str(),
            escape(text)
        );
    }

    /// A figure's title: bold, 13 px, centred on the figure's width at baseline `y`.
    pub fn title(&mut self, y: f64, text: &str) {
        self.text(
            self.width / 2.0,
            y,
            text,
            13.0,
            Anchor::Middle,
            r#"font-weight="bold""#,
        );
    }

    /// A row of legend swatches from (x, baseline y): a 12 × 10 box of each colour and its
    /// label, `char_w` page pixels a character of label.
    pub fn legend(&mut self, x: f64, y: f64, items: &[(&str, &str)], size: f64, char_w: f64) {
        let mut lx = x;
        for &(label, color) in items {
            self.rect(
                lx,
                y - 9.0,
                12.0,
                10.0,
                &format!(r##"fill="{color}" stroke="#666" stroke-width="0.5""##),
            );
            self.text(lx + 16.0, y, label, size, Anchor::Start, "");
            lx += 16.0 + char_w * label.chars().count() as f64 + 18.0;
        }
    }

    /// A text rotated by -90° around its anchor point (for y-axis labels).
    pub fn text_vertical(&mut self, x: f64, y: f64, text: &str, size: f64) {
        let _ = writeln!(
            self.body,
            r#"<text x="0" y="0" font-size="{}" text-anchor="middle" transform="translate({},{}) rotate(-90)">{}</text>"#,
            coord(size),
            coord(x),
            coord(y),
            escape(text)
        );
    }

    /// The finished `<svg>` element; `label` is its accessible name.
    pub fn finish(self, label: &str) -> String {
        format!(
            concat!(
                r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" "#,
                r##"role="img" aria-label="{label}" font-family="sans-serif" fill="#222">"##,
                "\n<title>{label}</title>\n{body}</svg>\n"
            ),
            w = coord(self.width),
            h = coord(self.height),
            label = escape(label),
            body = self.body
        )
    }
}

/// A linear map from data to pixels.
#[derive(Clone, Copy, Debug)]
pub struct Scale {
    pub d0: f64,
    pub d1: f64,
    pub r0: f64,
    pub r1: f64,
}

impl Scale {
    pub fn new(d0: f64, d1: f64, r0: f64, r1: f64) -> Scale {
        // A degenerate domain is widened so that the map stays finite.
        let (d0, d1) = if (d1 - d0).abs() < 1e-12 || !(d1 - d0).is_finite() {
            let m = if d0.is_finite() { d0 } else { 0.0 };
            let pad = if m == 0.0 { 1.0 } else { m.abs() * 0.1 };
            (m - pad, m + pad)
        } else {
            (d0, d1)
        };
        Scale { d0, d1, r0, r1 }
    }

    pub fn map(&self, v: f64) -> f64 {
        self.r0 + (v - self.d0) / (self.d1 - self.d0) * (self.r1 - self.r0)
    }
}

/// "Nice" tick values covering [lo, hi]: about `n` steps of 1, 2 or 5 × 10^k.
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo || n == 0 {
        return vec![];
    }
    let raw = (hi - lo) / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step - 1e-9).ceil();
    // Ticks are rounded to the step's decimals, so 3 × 0.1 is 0.3, not 0.30000000000000004.
    let scale = 10f64.powi((-step.log10().floor()).max(0.0) as i32 + 1);
    let mut out = Vec::new();
    let mut k = 0;
    loop {
        let v = (first + k as f64) * step;
        if v > hi + step * 1e-9 {
            break;
        }
        let v = (v * scale).round() / scale;
        out.push(if v == 0.0 { 0.0 } else { v });
        k += 1;
        if k > 1000 {
            break;
        }
    }
    out
}

/// The range [lo, hi] extended outward to tick boundaries, with a margin for flat data.
pub fn nice_range(lo: f64, hi: f64, n: usize) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let (lo, hi) = if hi - lo < 1e-12 {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        (lo - pad, hi + pad)
    } else {
        (lo, hi)
    };
    let ticks = nice_ticks(lo, hi, n);
    let step = if ticks.len() >= 2 {
        ticks[1] - ticks[0]
    } else {
        (hi - lo) / n.max(1) as f64
    };
    ((lo / step).floor() * step, (hi / step).ceil() * step)
}

/// A tick label: few digits, no exponent for ordinary magnitudes.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A plot frame: the inner rectangle and its two scales, with axes and grid lines drawn.
pub struct Frame {
    pub x: Scale,
    pub y: Scale,
}

impl Frame {
    /// Draws the axes of a plot occupying (left, top)–(right, bottom) with the data ranges,
    /// tick labels, light grid lines and axis titles.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        svg: &mut Svg,
        (left, top, right, bottom): (f64, f64, f64, f64),
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        x_title: &str,
        y_title: &str,
    ) -> Frame {
        let x = Scale::new(x0, x1, left, right);
        let y = Scale::new(y0, y1, bottom, top);
        svg.rect(
            left,
            top,
            right - left,
            bottom - top,
            r##"fill="#fff" stroke="#999" stroke-width="1""##,
        );
        for t in nice_ticks(x.d0, x.d1, 6) {
            let px = x.map(t);
            svg.line(px, top, px, bottom, r##"stroke="#eee""##);
            svg.line(px, bottom, px, bottom + 4.0, r##"stroke="#666""##);
            svg.text(px, bottom + 15.0, &tick_label(t), 11.0, Anchor::Middle, "");
        }
        for t in nice_ticks(y.d0, y.d1, 5) {
            let py = y.map(t);
            svg.line(left, py, right, py, r##"stroke="#eee""##);
            svg.line(left - 4.0, py, left, py, r##"stroke="#666""##);
            svg.text(left - 6.0, py + 4.0, &tick_label(t), 11.0, Anchor::End, "");
        }
        if !x_title.is_empty() {
            svg.text(
                (left + right) / 2.0,
                bottom + 32.0,
                x_title,
                12.0,
                Anchor::Middle,
                "",
            );
        }
        if !y_title.is_empty() {
            svg.text_vertical(left - 44.0, (top + bottom) / 2.0, y_title, 12.0);
        }
        Frame { x, y }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            nice_ticks(0.0, 100.0, 5),
            vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0]
        );
        assert_eq!(
            nice_ticks(-0.3, 0.3, 6),
            vec![-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3]
        );
        assert!(nice_ticks(f64::NAN, 1.0, 5).is_empty());
        assert!(nice_ticks(1.0, 1.0, 5).is_empty());
        let (lo, hi) = nice_range(-487.0, 12.0, 5);
        assert!(lo <= -487.0 && hi >= 12.0);
        assert!(nice_range(5.0, 5.0, 5).0 < 5.0);
    }

    #[test]
    fn coordinates_and_labels_are_compact() {
        assert_eq!(coord(1.0), "1");
        assert_eq!(coord(1.256), "1.26");
        assert_eq!(coord(-0.001), "0");
        assert_eq!(coord(f64::NAN), "0");
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(1000.0), "1000");
    }

    #[test]
    fn tenths_and_relative_paths_land_where_absolute_ones_would() {
        assert_eq!(
            [123, -5, 40, 0, -120, 7].map(tenths),
            ["12.3", "-0.5", "4", "0", "-12", "0.7"]
        );
        assert_eq!(to_tenths(1.26), 13);
        assert_eq!(to_tenths(f64::NAN), 0);
        let mut p = RelPath::default();
        p.polygon(&[(10, 20), (30, 20), (30, 5)]);
        p.line(&[(12, 22), (15, 25)]);
        p.polygon(&[(20, 20), (21, 21)]);
        // Moves are relative to the last polygon's start (where z leaves the pen) or to the
        // line's end; points relative to the one before.
        assert_eq!(p.d, "m10 20l20 0 0 -15zm2 2l3 3m5 -5l1 1z");
    }

    #[test]
    fn text_is_escaped() {
        let mut s = Svg::new(10.0, 10.0);
        s.text(0.0, 0.0, "a<b & \"c\"", 10.0, Anchor::Start, "");
        let out = s.finish("x<y");
        assert!(out.contains("a&lt;b &amp; &quot;c&quot;"));
        assert!(out.contains(r#"aria-label="x&lt;y""#));
    }
}
