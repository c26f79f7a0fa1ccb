//! Result tables: per (method, config) SR with a Wilson interval, SPL/SoftSPL/DTS with t intervals,
//! the failure breakdown and per-category SR, as Markdown (`summary.md`) and JSON (`summary.json`).
//!
//! Intervals are 95%. SR uses the Wilson score interval, which stays inside [0, 1] and behaves at
//! SR near 0 or 1 where the normal approximation does not. Means use `mean ± t · s / √N` with the
//! sample standard deviation `s` and Student's t quantile with `N − 1` degrees of freedom (exact
//! for small N); SPL and SoftSPL intervals are clipped to [0, 1] and DTS to [0, ∞), their ranges.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::failure::FailureType;
use crate::results::{EPISODES_FILE, EpisodeRecord, ResultsError, read_records, write_atomic};

/// Confidence level of every interval.
pub const CONFIDENCE: f64 = 0.95;

/// The Markdown summary's file name.
pub const SUMMARY_MD: &str = "summary.md";

/// The JSON summary's file name.
pub const SUMMARY_JSON: &str = "summary.json";

/// Quantile of the standard normal distribution (Acklam's rational approximation, relative error
/// below 1.2e-9). `None` unless `0 < p < 1`.
fn normal_quantile(p: f64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) {
        return None;
    }
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    const P_LOW: f64 = 0.02425;
    Some(if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - P_LOW {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    })
}

/// `P(|T| <= t)` for Student's t with `dof` degrees of freedom, `t >= 0`, by the exact finite
/// series for integer degrees of freedom (Abramowitz & Stegun 26.7.3 and 26.7.4).
fn t_central_probability(t: f64, dof: u64) -> f64 {
    let theta = (t / (dof as f64).sqrt()).atan();
    let (s, c) = theta.sin_cos();
    let c2 = c * c;
    if dof.is_multiple_of(2) {
        // sin θ · (1 + 1/2 cos²θ + 1·3/(2·4) cos⁴θ + …), up to cos^(dof−2).
        let (mut term, mut sum) = (1.0, 1.0);
        for k in (2..dof).step_by(2) {
            term *= (k - 1) as f64 / k as f64 * c2;
            sum += term;
        }
        s * sum
    } else {
        // 2/π · (θ + sin θ · (cos θ + 2/3 cos³θ + …)), the bracket empty for dof = 1.
        let mut sum = 0.0;
        if dof > 1 {
            let mut term = c;
            sum = c;
            for k in (3..dof - 1).step_by(2) {
                term *= (k - 1) as f64 / k as f64 * c2;
                sum += term;
            }
        }
        std::f64::consts::FRAC_2_PI * (theta + s * sum)
    }
}

/// Quantile of Student's t distribution with `dof` degrees of freedom: the `t` with
/// `P(T <= t) = p`. Exact (bisection on the closed-form CDF) up to 1000 degrees of freedom, then
/// the Cornish-Fisher expansion around the normal quantile. `None` unless `0 < p < 1`, `dof >= 1`.
pub fn t_quantile(p: f64, dof: u64) -> Option<f64> {
    if !(p > 0.0 && p < 1.0) || dof == 0 {
        return None;
    }
    if p < 0.5 {
        return t_quantile(1.0 - p, dof).map(|t| -t);
    }
    if dof > 1000 {
        let z = normal_quantile(p)?;
        let n = dof as f64;
        let z2 = z * z;
        return Some(
            z + z * (z2 + 1.0) / (4.0 * n)
                + z * ((5.0 * z2 + 16.0) * z2 + 3.0) / (96.0 * n * n)
                + z * (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) / (384.0 * n.powi(3)),
        );
    }
    let target = 2.0 * p - 1.0;
    let mut hi = 1.0;
    while t_central_probability(hi, dof) < target {
        hi *= 2.0;
        if !hi.is_finite() {
            return None;
        }
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_central_probability(mid, dof) < target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The Wilson score interval for `successes` out of `n` at normal quantile `z`; `(0, 1)` when
/// `n == 0` (nothing is known).
fn wilson_interval(successes: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n_f = n as f64;
    let p = successes as f64 / n_f;
    let z2 = z * z;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// A success rate with its Wilson interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// Successes.
    pub successes: usize,
    /// Episodes.
    pub n: usize,
    /// `successes / n`.
    pub value: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end of the interval.
    pub high: f64,
}

impl Rate {
    /// The rate of `successes` in `n` (`n > 0`) with its 95% Wilson interval.
    pub fn new(successes: usize, n: usize) -> Self {
        let z = normal_quantile(0.5 + CONFIDENCE / 2.0).expect("the confidence is in (0, 1)");
        let (low, high) = wilson_interval(successes, n, z);
        Self {
            successes,
            n,
            value: if n == 0 {
                0.0
            } else {
                successes as f64 / n as f64
            },
            low,
            high,
        }
    }
}

/// A mean with its t interval; the spread and interval are unknown below two samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanInterval {
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation (`N − 1` denominator).
    pub std: Option<f64>,
    /// Lower end of the interval.
    pub low: Option<f64>,
    /// Upper end of the interval.
    pub high: Option<f64>,
}

impl MeanInterval {
    /// The mean of `values` with a 95% interval clipped to `[min, max]`.
    pub fn new(values: &[f64], min: f64, max: f64) -> Self {
        let n = values.len();
        if n == 0 {
            return Self {
                mean: 0.0,
                std: None,
                low: None,
                high: None,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Self {
                mean,
                std: None,
                low: None,
                high: None,
            };
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let std = var.sqrt();
        let t = t_quantile(0.5 + CONFIDENCE / 2.0, (n - 1) as u64)
            .expect("the confidence is in (0, 1) and dof >= 1");
        let half = t * std / (n as f64).sqrt();
        Self {
            mean,
            std: Some(std),
            low: Some((mean - half).max(min)),
            high: Some((mean + half).min(max)),
        }
    }
}

/// A failure count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailureCount {
    /// Episodes that failed this way.
    pub count: usize,
    /// Percent of all episodes (successes included).
    pub percent: f64,
}

impl FailureCount {
    fn new(count: usize, n: usize) -> Self {
        Self {
            count,
            percent: if n == 0 {
                0.0
            } else {
                100.0 * count as f64 / n as f64
            },
        }
    }
}

/// The failure-type breakdown.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailureBreakdown {
    /// Detection failures.
    pub detection: FailureCount,
    /// Planning failures.
    pub planning: FailureCount,
    /// Exploration failures.
    pub exploration: FailureCount,
    /// Failed episodes without a failure type.
    pub unclassified: FailureCount,
}

/// One category's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CategorySummary {
    /// Category name.
    pub category: String,
    /// Episodes.
    pub n: usize,
    /// Success rate.
    pub sr: Rate,
    /// SPL.
    pub spl: MeanInterval,
}

/// The results of one (method, config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodSummary {
    /// Method name.
    pub method: String,
    /// Config hash.
    pub config_hash: String,
    /// Episodes.
    pub n: usize,
    /// Success rate.
    pub sr: Rate,
    /// SPL.
    pub spl: MeanInterval,
    /// SoftSPL.
    pub soft_spl: MeanInterval,
    /// Distance to success, metres.
    pub dts: MeanInterval,
    /// Why episodes failed.
    pub failures: FailureBreakdown,
    /// Per-category results, by name.
    pub categories: Vec<CategorySummary>,
}

/// The summary of a results file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Confidence level of the intervals.
    pub confidence: f64,
    /// One entry per (method, config), sorted.
    pub methods: Vec<MethodSummary>,
}

fn summarize_group(method: &str, config_hash: &str, recs: &[&EpisodeRecord]) -> MethodSummary {
    let n = recs.len();
    let values = |f: fn(&EpisodeRecord) -> f64| recs.iter().map(|r| f(r)).collect::<Vec<_>>();
    let successes = recs.iter().filter(|r| r.metrics.success).count();
    let count = |t: FailureType| recs.iter().filter(|r| r.failure == Some(t)).count();
    let unclassified = recs
        .iter()
        .filter(|r| !r.metrics.success && r.failure.is_none())
        .count();
    let mut by_cat: BTreeMap<&str, Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in recs {
        by_cat.entry(r.category.as_str()).or_default().push(r);
    }
    let categories = by_cat
        .into_iter()
        .map(|(category, rs)| {
            let spl: Vec<f64> = rs.iter().map(|r| r.metrics.spl).collect();
            CategorySummary {
                category: category.to_string(),
                n: rs.len(),
                sr: Rate::new(rs.iter().filter(|r| r.metrics.success).count(), rs.len()),
                spl: MeanInterval::new(&spl, 0.0, 1.0),
            }
        })
        .collect();
    MethodSummary {
        method: method.to_string(),
        config_hash: config_hash.to_string(),
        n,
        sr: Rate::new(successes, n),
        spl: MeanInterval::new(&values(|r| r.metrics.spl), 0.0, 1.0),
        soft_spl: MeanInterval::new(&values(|r| r.metrics.soft_spl), 0.0, 1.0),
        dts: MeanInterval::new(&values(|r| r.metrics.dts), 0.0, f64::INFINITY),
        failures: FailureBreakdown {
            detection: FailureCount::new(count(FailureType::Detection), n),
            planning: FailureCount::new(count(FailureType::Planning), n),
            exploration: FailureCount::new(count(FailureType::Exploration), n),
            unclassified: FailureCount::new(unclassified, n),
        },
        categories,
    }
}

/// Summarises records per (method, config hash).
pub fn summarize(records: &[EpisodeRecord]) -> Summary {
    let mut groups: BTreeMap<(&str, &str), Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        groups
            .entry((r.method.as_str(), r.config_hash.as_str()))
            .or_default()
            .push(r);
    }
    // In episode order, not file order: floating-point sums then do not depend on the order
    // records finished in (workers, shards, merges), to the last bit.
    for rs in groups.values_mut() {
        rs.sort_by(|a, b| a.episode_id.cmp(&b.episode_id));
    }
    Summary {
        confidence: CONFIDENCE,
        methods: groups
            .into_iter()
            .map(|((m, c), rs)| summarize_group(m, c, &rs))
            .collect(),
    }
}

/// `53.1 [43.3, 62.5]` in percent.
fn pct_rate(r: &Rate) -> String {
    format!(
        "{:.1} [{:.1}, {:.1}]",
        100.0 * r.value,
        100.0 * r.low,
        100.0 * r.high
    )
}

/// A mean and its interval, scaled and with `digits` decimals.
fn mean_cell(m: &MeanInterval, scale: f64, digits: usize) -> String {
    match (m.low, m.high) {
        (Some(lo), Some(hi)) => format!(
            "{:.d$} [{:.d$}, {:.d$}]",
            scale * m.mean,
            scale * lo,
            scale * hi,
            d = digits
        ),
        _ => format!("{:.d$} [n/a]", scale * m.mean, d = digits),
    }
}

fn failure_cell(f: &FailureCount) -> String {
    format!("{} ({:.1}%)", f.count, f.percent)
}

impl Summary {
    /// The tables as Markdown: overall results, failure breakdown, per-category SR.
    pub fn to_markdown(&self) -> String {
        let mut s = String::new();
        let ci = format!("{:.0}% CI", 100.0 * self.confidence);
        writeln!(s, "## Results\n").ok();
        writeln!(
            s,
            "| Method | Config | N | SR % ({ci}) | SPL % ({ci}) | SoftSPL % ({ci}) | DTS m ({ci}) |"
        )
        .ok();
        writeln!(s, "|---|---|---:|---|---|---|---|").ok();
        for m in &self.methods {
            writeln!(
                s,
                "| {} | `{}` | {} | {} | {} | {} | {} |",
                m.method,
                m.config_hash,
                m.n,
                pct_rate(&m.sr),
                mean_cell(&m.spl, 100.0, 1),
                mean_cell(&m.soft_spl, 100.0, 1),
                mean_cell(&m.dts, 1.0, 2)
            )
            .ok();
        }
        writeln!(s, "\n## Failures (% of all episodes)\n").ok();
        writeln!(
            s,
            "| Method | Config | Detection | Planning | Exploration | Unclassified |"
        )
        .ok();
        writeln!(s, "|---|---|---:|---:|---:|---:|").ok();
        for m in &self.methods {
            let f = &m.failures;
            writeln!(
                s,
                "| {} | `{}` | {} | {} | {} | {} |",
                m.method,
                m.config_hash,
                failure_cell(&f.detection),
                failure_cell(&f.planning),
                failure_cell(&f.exploration),
                failure_cell(&f.unclassified)
            )
            .ok();
        }
        writeln!(s, "\n## Per category\n").ok();
        writeln!(
            s,
            "| Method | Config | Category | N | SR % ({ci}) | SPL % ({ci}) |"
        )
        .ok();
        writeln!(s, "|---|---|---|---:|---|---|").ok();
        for m in &self.methods {
            for c in &m.categories {
                writeln!(
                    s,
                    "| {} | `{}` | {} | {} | {} | {} |",
                    m.method,
                    m.config_hash,
                    c.category,
                    c.n,
                    pct_rate(&c.sr),
                    mean_cell(&c.spl, 100.0, 1)
                )
                .ok();
            }
        }
        s
    }

    /// The summary as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("summaries always serialise")
    }

    /// Writes `summary.md` and `summary.json` into `out_dir`, each atomically.
    pub fn write(&self, out_dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(out_dir)?;
        write_atomic(&out_dir.join(SUMMARY_MD), self.to_markdown().as_bytes())?;
        let mut json = self.to_json();
        json.push('\n');
        write_atomic(&out_dir.join(SUMMARY_JSON), json.as_bytes())
    }
}

/// Reads `<out_dir>/episodes.jsonl`, summarises it and writes `summary.md` and `summary.json`
/// next to it.
pub fn write_summary(out_dir: &Path) -> Result<Summary, ResultsError> {
    let path = out_dir.join(EPISODES_FILE);
    let summary = summarize(&read_records(&path)?.records);
    summary
        .write(out_dir)
        .map_err(|source| ResultsError::Io { path, source })?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::tests::{record, temp_dir};

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn a_summary_does_not_depend_on_the_order_of_its_records() {
        // Sums of these SPLs differ in the last bits between orders; the summary must not.
        let rs: Vec<EpisodeRecord> = (0..40)
            .map(|i| {
                let mut r = record(&format!("ep-{i:02}"), "c", i % 3 != 0);
                r.metrics.spl = if r.metrics.success {
                    1.0 / (1.0 + i as f64).sqrt()
                } else {
                    0.0
                };
                r.metrics.soft_spl = 0.1 + (i as f64 * 0.37).sin().abs() * 0.9;
                r
            })
            .collect();
        let mut shuffled = rs.clone();
        let mut rng = gamap_task::rng::SimRng::stream(7, "shuffle");
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, rng.below(i + 1));
        }
        assert_ne!(shuffled, rs);
        let json = |s: &Summary| serde_json::to_string(s).unwrap();
        assert_eq!(json(&summarize(&shuffled)), json(&summarize(&rs)));
    }

    #[test]
    fn normal_quantiles_match_tables() {
        let z = |p| normal_quantile(p).unwrap();
        assert!(close(z(0.975), 1.959_963_985, 1e-8));
        assert!(close(z(0.995), 2.575_829_304, 1e-8));
        assert!(close(z(0.5), 0.0, 1e-12));
        assert!(close(z(0.025), -1.959_963_985, 1e-8));
        assert!(close(z(0.001), -3.090_232_306, 1e-7));
        assert!(close(z(0.9), 1.281_551_566, 1e-8));
        assert_eq!(normal_quantile(1.0), None);
        assert_eq!(normal_quantile(f64::NAN), None);
    }

    #[test]
    fn t_quantiles_match_tables() {
        // Two-sided 95% critical values from standard t tables.
        let cases = [
            (1, 12.7062),
            (2, 4.3027),
            (3, 3.1824),
            (4, 2.7764),
            (5, 2.5706),
            (9, 2.2622),
            (10, 2.2281),
            (29, 2.0452),
            (30, 2.0423),
            (100, 1.9840),
            (1000, 1.9623),
        ];
        for (dof, want) in cases {
            let got = t_quantile(0.975, dof).unwrap();
            assert!(close(got, want, 6e-5), "dof {dof}: {got} vs {want}");
        }
        // Closed forms: dof 1 is Cauchy, tan(π(p − 1/2)); dof 2 is 2(p−1/2)·√(2 / (1 − (2p−1)²)).
        for p in [0.6, 0.9, 0.99, 0.999] {
            let cauchy = (std::f64::consts::PI * (p - 0.5)).tan();
            assert!(close(
                t_quantile(p, 1).unwrap(),
                cauchy,
                1e-9 * cauchy.max(1.0)
            ));
            let a = 2.0 * p - 1.0;
            let two = a * (2.0 / (1.0 - a * a)).sqrt();
            assert!(close(t_quantile(p, 2).unwrap(), two, 1e-9 * two.max(1.0)));
        }
        // 99% two-sided with 5 dof, and symmetry.
        assert!(close(t_quantile(0.995, 5).unwrap(), 4.0321, 6e-5));
        assert!(close(
            t_quantile(0.025, 9).unwrap(),
            -t_quantile(0.975, 9).unwrap(),
            1e-12
        ));
        // The Cornish-Fisher branch joins the exact one smoothly and tends to the normal.
        let exact = t_quantile(0.975, 1000).unwrap();
        let cf = t_quantile(0.975, 1001).unwrap();
        assert!(cf < exact && exact - cf < 1e-5, "{exact} {cf}");
        assert!(close(t_quantile(0.975, 2000).unwrap(), 1.961_151, 2e-6));
        assert_eq!(t_quantile(0.975, 0), None);
        assert_eq!(t_quantile(0.0, 5), None);
    }

    #[test]
    fn wilson_intervals_match_hand_values() {
        let z = 1.959_963_985;
        let (lo, hi) = wilson_interval(7, 10, z);
        assert!(
            close(lo, 0.3968, 5e-4) && close(hi, 0.8922, 5e-4),
            "{lo} {hi}"
        );
        // 0/10: lower end exactly 0, upper z²/(n + z²) = 3.8415 / 13.8415.
        let (lo, hi) = wilson_interval(0, 10, z);
        assert_eq!(lo, 0.0);
        assert!(close(hi, 3.841_459 / 13.841_459, 1e-6));
        // 10/10 mirrors 0/10.
        let (lo, hi) = wilson_interval(10, 10, z);
        assert!(close(lo, 10.0 / 13.841_459, 1e-6) && close(hi, 1.0, 1e-12));
        // 50/100: centre 0.5, [0.4038, 0.5962].
        let (lo, hi) = wilson_interval(50, 100, z);
        assert!(
            close(lo, 0.4038, 5e-4) && close(hi, 0.5962, 5e-4),
            "{lo} {hi}"
        );
        assert_eq!(wilson_interval(0, 0, z), (0.0, 1.0));
    }

    #[test]
    fn mean_interval_uses_sample_std_and_t() {
        // 1..=10: mean 5.5, s = √(82.5/9) = 3.02765, half = 2.2622 · s / √10 = 2.16589.
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        let m = MeanInterval::new(&v, f64::NEG_INFINITY, f64::INFINITY);
        assert!(close(m.mean, 5.5, 1e-12));
        assert!(close(m.std.unwrap(), 3.027_650, 1e-6));
        assert!(close(m.low.unwrap(), 5.5 - 2.165_9, 2e-4));
        assert!(close(m.high.unwrap(), 5.5 + 2.165_9, 2e-4));
        // Clipping to the metric's range.
        let m = MeanInterval::new(&[0.0, 0.0, 1.0], 0.0, 1.0);
        assert_eq!(m.low, Some(0.0));
        assert_eq!(m.high, Some(1.0));
        let one = MeanInterval::new(&[0.4], 0.0, 1.0);
        assert_eq!((one.mean, one.low, one.std), (0.4, None, None));
    }

    #[test]
    fn summary_groups_counts_and_renders() {
        let mut recs = Vec::new();
        // Method a: 10 episodes, 7 successes; chairs 4/5, beds 3/5.
        for i in 0..10 {
            let mut r = record(&format!("e{i}"), "h1", i < 7);
            r.method = "a".into();
            r.category = if i % 2 == 0 { "chair" } else { "bed" }.into();
            r.metrics.spl = if r.metrics.success { 0.5 } else { 0.0 };
            r.failure = match i {
                7 => Some(FailureType::Detection),
                8 => Some(FailureType::Planning),
                9 => None,
                _ => None,
            };
            recs.push(r);
        }
        // Method b, same episodes, other config: 1/2.
        for i in 0..2 {
            let mut r = record(&format!("e{i}"), "h2", i == 0);
            r.method = "b".into();
            recs.push(r);
        }
        let s = summarize(&recs);
        assert_eq!(s.methods.len(), 2);
        let a = &s.methods[0];
        assert_eq!(
            (a.method.as_str(), a.config_hash.as_str(), a.n),
            ("a", "h1", 10)
        );
        assert_eq!(a.sr.successes, 7);
        assert!(close(a.sr.low, 0.3968, 5e-4) && close(a.sr.high, 0.8922, 5e-4));
        assert!(close(a.spl.mean, 0.35, 1e-12));
        assert_eq!(a.failures.detection.count, 1);
        assert_eq!(a.failures.planning.count, 1);
        assert_eq!(a.failures.exploration.count, 0);
        assert_eq!(a.failures.unclassified.count, 1);
        assert!(close(a.failures.detection.percent, 10.0, 1e-12));
        let cats: Vec<(&str, usize, usize)> = a
            .categories
            .iter()
            .map(|c| (c.category.as_str(), c.n, c.sr.successes))
            .collect();
        // Successes are e0..e6: chairs e0 e2 e4 e6 (4 of 5), beds e1 e3 e5 (3 of 5).
        assert_eq!(cats, [("bed", 5, 3), ("chair", 5, 4)]);

        let md = s.to_markdown();
        assert!(md.contains("| a | `h1` | 10 | 70.0 [39.7, 89.2] |"), "{md}");
        assert!(
            md.contains("| 1 (10.0%) | 1 (10.0%) | 0 (0.0%) | 1 (10.0%) |"),
            "{md}"
        );
        assert!(md.contains("| a | `h1` | chair | 5 | 80.0 ["), "{md}");
        assert!(md.contains("| b | `h2` | 2 | 50.0 ["), "{md}");

        // serde_json's default float parsing may be off by one ulp, so compare loosely.
        let back: Summary = serde_json::from_str(&s.to_json()).unwrap();
        assert_eq!(back.methods.len(), 2);
        assert_eq!(back.methods[0].categories, {
            let mut c = back.methods[0].categories.clone();
            c.sort_by(|x, y| x.category.cmp(&y.category));
            c
        });
        assert!(close(
            back.methods[1].dts.high.unwrap(),
            s.methods[1].dts.high.unwrap(),
            1e-12
        ));
        assert_eq!(back.methods[0].failures, s.methods[0].failures);
    }

    #[test]
    fn write_summary_puts_both_files_in_the_out_dir() {
        let dir = temp_dir("summary");
        {
            let f = crate::results::ResultsFile::open(&dir).unwrap();
            f.append(&record("x", "h", true)).unwrap();
            f.append(&record("y", "h", false)).unwrap();
        }
        let s = write_summary(&dir).unwrap();
        assert_eq!(s.methods[0].n, 2);
        let md = std::fs::read_to_string(dir.join(SUMMARY_MD)).unwrap();
        assert!(md.contains("| fake | `h` | 2 | 50.0 ["), "{md}");
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(SUMMARY_JSON)).unwrap())
                .unwrap();
        assert_eq!(json["methods"][0]["sr"]["successes"], 1);
        assert_eq!(json["methods"][0]["failures"]["exploration"]["count"], 1);
        std::fs::remove_dir_all(dir).ok();
    }
}
