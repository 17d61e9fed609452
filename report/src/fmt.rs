//! Text formatting shared by the page and the figures: HTML escaping, and numbers where a
//! missing or undefined value (NaN, `None`) always reads "n/a", never 0.

use indoor_core::stats::Verdict;

/// What a missing or undefined number prints as.
pub const NA: &str = "n/a";

/// Escapes text for HTML and SVG (element content and quoted attribute values).
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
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

/// `x` with `digits` significant digits (at least the units), "n/a" when NaN, "∞" when
/// infinite. Plain notation between 1e-3 and 1e7, scientific outside.
pub fn num(x: f64, digits: usize) -> String {
    if x.is_nan() {
        return NA.into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "∞".into() } else { "-∞".into() };
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-3..1e7).contains(&a) {
        return format!("{:.*e}", digits.saturating_sub(1), x);
    }
    let magnitude = a.log10().floor() as i64; // 0 for 1..10
    let decimals = (digits as i64 - 1 - magnitude).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.starts_with("-") && s[1..].chars().all(|c| c == '0' || c == '.') {
        return s[1..].to_string();
    }
    s
}

/// Degrees of freedom: a whole number as such ("38"), a fractional one (Welch) to 0.1.
pub fn df(x: f64) -> String {
    if x.is_finite() && x.fract() == 0.0 {
        format!("{x:.0}")
    } else if x.is_finite() {
        format!("{x:.1}")
    } else {
        num(x, 3)
    }
}

/// An optional number.
pub fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| NA.into(), |x| num(x, digits))
}

/// A mean with its standard error: "12.3 ± 4.5"; either part may be "n/a".
pub fn pm(mean: f64, sem: f64) -> String {
    format!("{} ± {}", num(mean, 4), num(sem, 2))
}

/// A p-value: "n/a" when undefined, three decimals down to 0.001, then scientific; an exact
/// zero (an infinite statistic) prints as "< 1e-300" rather than "0".
pub fn p(p: f64) -> String {
    if p.is_nan() {
        NA.into()
    } else if p <= 0.0 {
        "< 1e-300".into()
    } else if p < 0.001 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

pub fn opt_p(x: Option<f64>) -> String {
    x.map_or_else(|| NA.into(), p)
}

/// The verdict as a reader sees it, and the CSS class of its colour.
pub fn verdict(v: Verdict, trivial: bool) -> (&'static str, &'static str) {
    if trivial {
        return ("trivial (L = G)", "v-trivial");
    }
    match v {
        Verdict::GBetter => ("G > L", "v-g"),
        Verdict::LBetter => ("L > G", "v-l"),
        Verdict::NoDifference => ("no difference", "v-none"),
        Verdict::Undetermined => ("undetermined", "v-undet"),
    }
}

/// The verdict as in report.json and the CSV files (serde's name).
pub fn verdict_code(v: Verdict) -> &'static str {
    match v {
        Verdict::GBetter => "GBetter",
        Verdict::LBetter => "LBetter",
        Verdict::NoDifference => "NoDifference",
        Verdict::Undetermined => "Undetermined",
    }
}

/// Mean of a sample, NaN when empty.
pub use indoor_core::stats::mean_or_nan as mean;

/// Standard error of the mean (ddof = 1), NaN for fewer than two values.
pub fn sem(xs: &[f64]) -> f64 {
    indoor_core::stats::sem(xs).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undefined_numbers_read_na() {
        assert_eq!(num(f64::NAN, 3), "n/a");
        assert_eq!(p(f64::NAN), "n/a");
        assert_eq!(opt(None, 3), "n/a");
        assert_eq!(opt_p(None), "n/a");
        assert_eq!(pm(3.0, f64::NAN), "3.000 ± n/a");
        assert_eq!(num(f64::INFINITY, 3), "∞");
        assert_eq!(df(f64::NAN), "n/a");
        assert_eq!(df(38.0), "38");
        assert_eq!(df(37.23), "37.2");
    }

    #[test]
    fn numbers_have_sensible_digits() {
        assert_eq!(num(-290.675, 4), "-290.7");
        assert_eq!(num(0.0834, 3), "0.0834");
        assert_eq!(num(12345.6, 3), "12346");
        assert_eq!(num(-0.00001, 2), "-1.0e-5");
        assert_eq!(num(-0.0001, 1), "-1e-4");
        assert_eq!(num(-0.0004, 1), "-4e-4");
        assert_eq!(num(-0.04, 1), "-0.04");
        assert_eq!(num(-0.00049, 1), "-5e-4");
        assert_eq!(p(0.0834), "0.083");
        assert_eq!(p(0.00002), "2.0e-5");
        assert_eq!(p(0.0), "< 1e-300");
        assert_eq!(p(1.0), "1.000");
    }

    #[test]
    fn escaping() {
        assert_eq!(
            escape(r#"<a href="x">&'</a>"#),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;&lt;/a&gt;"
        );
    }
}
