//! Paired comparison of two runs over the same episodes (`gamap eval compare`): the exact
//! McNemar test on success (only the discordant episodes carry information) and the paired
//! t test on SPL, over all shared episodes or a subset (the held-out sofa apart).
//!
//! Both runs see the same episodes, so comparing their two SR intervals side by side throws
//! away the pairing and is far less sensitive than these tests.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::results::EpisodeRecord;
use crate::summary::MeanInterval;

/// Two-sided exact McNemar p-value for `b` episodes only the first run solved and `c` only the
/// second: twice the binomial(b + c, ½) tail at min(b, c), capped at 1 (1 with no discordant
/// episode).
fn mcnemar_exact_p(b: usize, c: usize) -> f64 {
    let n = b + c;
    let k = b.min(c);
    // pmf(0) = 2^-n, then pmf(i + 1) = pmf(i) · (n − i) / (i + 1); exact enough to n ≈ 1000.
    let mut pmf = 0.5f64.powi(n as i32);
    let mut tail = 0.0;
    for i in 0..=k {
        tail += pmf;
        pmf *= (n - i) as f64 / (i + 1) as f64;
    }
    (2.0 * tail).min(1.0)
}

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, nine terms: ~15 digits).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < TINY { TINY } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        d = if d.abs() < TINY { TINY } else { d };
        c = 1.0 + aa / c;
        c = if c.abs() < TINY { TINY } else { c };
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularized incomplete beta function `I_x(a, b)`.
fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Two-sided p-value of Student's t statistic `t` with `dof` degrees of freedom.
fn t_two_sided_p(t: f64, dof: f64) -> f64 {
    if !t.is_finite() {
        return if t.is_nan() { f64::NAN } else { 0.0 };
    }
    incomplete_beta(dof / 2.0, 0.5, dof / (dof + t * t))
}

/// One run against another over their shared episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedComparison {
    /// Episodes both runs have.
    pub pairs: usize,
    /// Successes of the first run (A) and of the second (B) on those.
    pub successes: [usize; 2],
    /// Episodes only A solved.
    pub only_a: usize,
    /// Episodes only B solved.
    pub only_b: usize,
    /// Exact McNemar p-value on success (two-sided).
    pub mcnemar_p: f64,
    /// SPL of B minus SPL of A per episode: mean with its 95 % t interval.
    pub spl_difference: MeanInterval,
    /// Paired t test p-value on SPL (two-sided); `None` below two pairs or with no spread.
    pub spl_p: Option<f64>,
}

/// The last record of each episode id (a results file may hold re-runs).
fn by_episode(records: &[EpisodeRecord]) -> BTreeMap<&str, &EpisodeRecord> {
    records.iter().map(|r| (r.episode_id.as_str(), r)).collect()
}

/// The episodes both runs have and `keep` accepts (judged on A's record), as (A, B) pairs.
fn shared_episodes<'r>(
    a: &'r [EpisodeRecord],
    b: &'r [EpisodeRecord],
    keep: impl Fn(&EpisodeRecord) -> bool,
) -> Vec<(&'r EpisodeRecord, &'r EpisodeRecord)> {
    let (a, b) = (by_episode(a), by_episode(b));
    a.iter()
        .filter_map(|(id, ra)| b.get(id).map(|rb| (*ra, *rb)))
        .filter(|(ra, _)| keep(ra))
        .collect()
}

/// Compares B against A over the episodes both have and `keep` accepts.
pub fn compare(
    a: &[EpisodeRecord],
    b: &[EpisodeRecord],
    keep: impl Fn(&EpisodeRecord) -> bool,
) -> PairedComparison {
    let pairs = shared_episodes(a, b, keep);
    let count = |f: &dyn Fn(&(&EpisodeRecord, &EpisodeRecord)) -> bool| {
        pairs.iter().filter(|p| f(p)).count()
    };
    let only_a = count(&|(x, y)| x.metrics.success && !y.metrics.success);
    let only_b = count(&|(x, y)| !x.metrics.success && y.metrics.success);
    let diffs: Vec<f64> = pairs
        .iter()
        .map(|(x, y)| y.metrics.spl - x.metrics.spl)
        .collect();
    let spl_difference = MeanInterval::new(&diffs, -1.0, 1.0);
    let spl_p = spl_difference.std.filter(|s| *s > 0.0).map(|s| {
        let n = diffs.len() as f64;
        t_two_sided_p(spl_difference.mean / (s / n.sqrt()), n - 1.0)
    });
    PairedComparison {
        pairs: pairs.len(),
        successes: [
            count(&|(x, _)| x.metrics.success),
            count(&|(_, y)| y.metrics.success),
        ],
        only_a,
        only_b,
        mcnemar_p: mcnemar_exact_p(only_a, only_b),
        spl_difference,
        spl_p,
    }
}

/// Success within a step count, paired: the episodes each run solved in at most `steps` of its
/// own steps. This is the time-to-success curve of the same runs, not a run with a budget of
/// `steps`: there, the last resort (at 85 % of the budget) and the episode's end come sooner, so
/// only episodes solved by 85 % of `steps` are known to end the same way.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolvedWithin {
    /// The step count.
    pub steps: usize,
    /// Episodes both runs have.
    pub pairs: usize,
    /// Episodes A and B solved within `steps`.
    pub successes: [usize; 2],
    /// Episodes only A solved within `steps`.
    pub only_a: usize,
    /// Episodes only B solved within `steps`.
    pub only_b: usize,
    /// Exact McNemar p-value (two-sided).
    pub mcnemar_p: f64,
}

/// Compares B against A on success within `steps`, over the episodes both have and `keep`
/// accepts.
pub fn compare_solved_within(
    a: &[EpisodeRecord],
    b: &[EpisodeRecord],
    steps: usize,
    keep: impl Fn(&EpisodeRecord) -> bool,
) -> SolvedWithin {
    let pairs = shared_episodes(a, b, keep);
    let solved = |r: &EpisodeRecord| r.metrics.success && r.metrics.steps <= steps;
    let count = |f: &dyn Fn(bool, bool) -> bool| {
        pairs
            .iter()
            .filter(|(x, y)| f(solved(x), solved(y)))
            .count()
    };
    let only_a = count(&|x, y| x && !y);
    let only_b = count(&|x, y| !x && y);
    SolvedWithin {
        steps,
        pairs: pairs.len(),
        successes: [count(&|x, _| x), count(&|_, y| y)],
        only_a,
        only_b,
        mcnemar_p: mcnemar_exact_p(only_a, only_b),
    }
}

/// A p-value as a table shows it.
pub fn format_p(p: f64) -> String {
    if p < 0.001 {
        "< 0.001".into()
    } else {
        format!("{p:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::tests::record;

    #[test]
    fn mcnemar_matches_the_binomial_tail_computed_by_hand() {
        // 2 · Σ_{i ≤ 27} C(72, i) / 2^72, with Python's exact integers: 0.0443709200080257.
        assert!((mcnemar_exact_p(45, 27) - 0.044_370_920_008_025_7).abs() < 1e-12);
        assert!((mcnemar_exact_p(27, 45) - mcnemar_exact_p(45, 27)).abs() < 1e-15);
        assert!((mcnemar_exact_p(51, 18) - 8.768_662_462_846_019e-5).abs() < 1e-15);
        // Three to none: 2 · 1/8.
        assert_eq!(mcnemar_exact_p(3, 0), 0.25);
        assert_eq!(mcnemar_exact_p(10, 10), 1.0);
        assert_eq!(mcnemar_exact_p(0, 0), 1.0);
    }

    #[test]
    fn t_p_values_match_the_tables_and_the_quantile_function() {
        // Student's t table, two-sided 5 % and 1 %.
        for (t, dof, p) in [
            (2.228, 10.0, 0.05),
            (2.086, 20.0, 0.05),
            (3.169, 10.0, 0.01),
            (12.706, 1.0, 0.05),
        ] {
            assert!((t_two_sided_p(t, dof) - p).abs() < 2e-4, "t {t} dof {dof}");
        }
        assert!((t_two_sided_p(0.0, 5.0) - 1.0).abs() < 1e-12);
        // Against the summary's quantiles (Cornish-Fisher, an independent method).
        for dof in [5u64, 30, 299] {
            for q in [0.9, 0.975, 0.995] {
                let t = crate::summary::t_quantile(q, dof).unwrap();
                let p = t_two_sided_p(t, dof as f64);
                assert!((p - 2.0 * (1.0 - q)).abs() < 1e-3, "dof {dof} q {q}: {p}");
            }
        }
    }

    #[test]
    fn pairs_are_matched_by_episode_and_counted_both_ways() {
        let rec = |id: &str, success: bool, spl: f64| {
            let mut r = record(id, "h", success);
            r.metrics.spl = spl;
            r
        };
        let a = vec![
            rec("e1", true, 0.5),
            rec("e2", false, 0.0),
            rec("e3", true, 0.4),
            rec("e4", false, 0.0),
            rec("only-in-a", true, 1.0),
        ];
        let b = vec![
            rec("e1", true, 0.7),
            rec("e2", true, 0.6),
            rec("e3", false, 0.0),
            rec("e4", true, 0.2),
        ];
        let c = compare(&a, &b, |_| true);
        assert_eq!(c.pairs, 4);
        assert_eq!(c.successes, [2, 3]);
        assert_eq!((c.only_a, c.only_b), (1, 2));
        assert_eq!(c.mcnemar_p, 1.0);
        // Differences 0.2, 0.6, −0.4, 0.2: mean 0.15.
        assert!((c.spl_difference.mean - 0.15).abs() < 1e-12);
        let sd = (((0.05f64).powi(2) * 2.0 + 0.45f64.powi(2) + 0.55f64.powi(2)) / 3.0).sqrt();
        let t = 0.15 / (sd / 2.0);
        assert!((c.spl_p.unwrap() - t_two_sided_p(t, 3.0)).abs() < 1e-12);
        // A subset: only e2 and e4.
        let s = compare(&a, &b, |r| r.episode_id == "e2" || r.episode_id == "e4");
        assert_eq!((s.pairs, s.only_a, s.only_b), (2, 0, 2));
        assert_eq!(s.mcnemar_p, 0.5);
    }

    #[test]
    fn solved_within_counts_only_successes_at_or_before_the_step_count() {
        let rec = |id: &str, success: bool, steps: usize| {
            let mut r = record(id, "h", success);
            r.metrics.steps = steps;
            r
        };
        // A solves e1 at 40, e2 at 90, e3 at 200; B solves e1 at 60, e2 at 50, fails e3 at 500,
        // solves e4 at 30 (A fails it at 500).
        let a = vec![
            rec("e1", true, 40),
            rec("e2", true, 90),
            rec("e3", true, 200),
            rec("e4", false, 500),
        ];
        let b = vec![
            rec("e1", true, 60),
            rec("e2", true, 50),
            rec("e3", false, 500),
            rec("e4", true, 30),
        ];
        // Within 50: A {e1}, B {e2, e4}.
        let w = compare_solved_within(&a, &b, 50, |_| true);
        assert_eq!(
            (w.pairs, w.successes, w.only_a, w.only_b),
            (4, [1, 2], 1, 2)
        );
        assert_eq!(w.mcnemar_p, 1.0);
        // Within 60 (inclusive): A {e1}, B {e1, e2, e4}.
        let w = compare_solved_within(&a, &b, 60, |_| true);
        assert_eq!((w.successes, w.only_a, w.only_b), ([1, 3], 0, 2));
        assert_eq!(w.mcnemar_p, 0.5);
        // Within the whole budget it is the plain success comparison.
        let w = compare_solved_within(&a, &b, 500, |_| true);
        let c = compare(&a, &b, |_| true);
        assert_eq!(
            (w.successes, w.only_a, w.only_b, w.mcnemar_p),
            (c.successes, c.only_a, c.only_b, c.mcnemar_p)
        );
        assert_eq!((w.only_a, w.only_b), (1, 1));
    }
}
