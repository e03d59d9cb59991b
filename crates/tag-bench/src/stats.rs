//! How sure a table's numbers are: the interquartile mean over seeds, percentile-bootstrap confidence intervals
//! over seeds, and the probability of improvement, after Agarwal et al. (2021), "Deep Reinforcement Learning at
//! the Edge of the Statistical Precipice" (the rliable library's definitions, written here from the paper).
//!
//! Every resample comes from a [`rand_chacha::ChaCha8Rng`] seeded by the caller: the same inputs and seed give the
//! same interval, bit for bit.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The interquartile mean: the mean of the scores left after dropping the lowest and the highest quarter
/// (⌊n/4⌋ each, as `scipy.stats.trim_mean(x, 0.25)`). `None` for no scores.
pub fn iqm(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let k = v.len() / 4;
    let mid = &v[k..v.len() - k];
    Some(mid.iter().sum::<f64>() / mid.len() as f64)
}

/// The arithmetic mean (`None` for no scores).
pub fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// A two-sided confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// How a bootstrap is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bootstrap {
    /// Resamples (rliable's default: 2000).
    pub reps: usize,
    /// Coverage, e.g. 0.95.
    pub level: f64,
    /// Seed of the resampling.
    pub seed: u64,
}

/// How the intervals of the tables are drawn: 2000 resamples, 95 %, seed 0 (rliable's defaults; the seed fixed
/// so that a table renders the same intervals every time).
pub const CELL_BOOTSTRAP: Bootstrap = Bootstrap {
    reps: 2000,
    level: 0.95,
    seed: 0,
};

impl Default for Bootstrap {
    fn default() -> Self {
        Self {
            reps: 2000,
            level: 0.95,
            seed: 0,
        }
    }
}

/// The `q`-quantile of sorted values, linearly interpolated between order statistics (numpy's default).
fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos - pos.floor());
    match v.get(i + 1) {
        Some(next) => v[i] + frac * (next - v[i]),
        None => v[i],
    }
}

/// A resample with replacement of `xs` into `buf`.
fn resample(xs: &[f64], rng: &mut ChaCha8Rng, buf: &mut Vec<f64>) {
    buf.clear();
    buf.extend((0..xs.len()).map(|_| xs[rng.random_range(0..xs.len())]));
}

/// The percentile interval of `stat` over resamples of each group with replacement, each group resampled
/// within itself (stratified: one group per method, or per method and row). `stat` gets the resampled groups
/// in the order given. `None` when a group is empty or `b` asks for no resamples or a coverage outside (0, 1).
/// With one score in a group that group does not vary: the interval says nothing of seeds it does not have.
pub fn bootstrap_ci(
    groups: &[&[f64]],
    stat: impl Fn(&[Vec<f64>]) -> f64,
    b: &Bootstrap,
) -> Option<Interval> {
    if groups.iter().any(|g| g.is_empty()) || b.reps == 0 || !(b.level > 0.0 && b.level < 1.0) {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(b.seed);
    let mut bufs: Vec<Vec<f64>> = groups.iter().map(|g| Vec::with_capacity(g.len())).collect();
    let mut stats: Vec<f64> = (0..b.reps)
        .map(|_| {
            for (g, buf) in groups.iter().zip(bufs.iter_mut()) {
                resample(g, &mut rng, buf);
            }
            stat(&bufs)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let tail = (1.0 - b.level) / 2.0;
    Some(Interval {
        lo: quantile_sorted(&stats, tail),
        hi: quantile_sorted(&stats, 1.0 - tail),
    })
}

/// The interval of the mean of `xs` over seeds.
pub fn mean_ci(xs: &[f64], b: &Bootstrap) -> Option<Interval> {
    bootstrap_ci(&[xs], |g| mean(&g[0]).unwrap_or(f64::NAN), b)
}

/// The interval of the interquartile mean of `xs` over seeds.
pub fn iqm_ci(xs: &[f64], b: &Bootstrap) -> Option<Interval> {
    bootstrap_ci(&[xs], |g| iqm(&g[0]).unwrap_or(f64::NAN), b)
}

/// The interval of mean(`a`) − mean(`b`), the two resampled apart (stratified by method).
pub fn difference_ci(a: &[f64], b_scores: &[f64], b: &Bootstrap) -> Option<Interval> {
    bootstrap_ci(
        &[a, b_scores],
        |g| mean(&g[0]).unwrap_or(f64::NAN) - mean(&g[1]).unwrap_or(f64::NAN),
        b,
    )
}

/// P(X > Y) for X drawn from `a` and Y from `b` (ties count one half): the probability that a run of the first
/// method beats a run of the second (the Mann–Whitney U statistic over n·m). `None` for no scores.
pub fn probability_of_improvement(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let wins: f64 = a
        .iter()
        .flat_map(|x| b.iter().map(move |y| (x, y)))
        .map(|(x, y)| match x.total_cmp(y) {
            std::cmp::Ordering::Greater => 1.0,
            std::cmp::Ordering::Equal => 0.5,
            std::cmp::Ordering::Less => 0.0,
        })
        .sum();
    Some(wins / (a.len() * b.len()) as f64)
}

/// What an interval of a difference says of "X > Y".
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The whole interval is above 0.
    Held,
    /// The whole interval is below 0.
    DidNotHold,
    /// The interval holds 0.
    Inconclusive,
}

impl Interval {
    /// The verdict of this interval of a difference X − Y on "X > Y".
    pub fn verdict(&self) -> Verdict {
        if self.lo > 0.0 {
            Verdict::Held
        } else if self.hi < 0.0 {
            Verdict::DidNotHold
        } else {
            Verdict::Inconclusive
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interquartile_mean_drops_a_quarter_at_each_end() {
        // scipy.stats.trim_mean([1, 2, 3, 4, 100], 0.25) = 3.0 (drops 1 and 100).
        assert_eq!(iqm(&[100.0, 2.0, 1.0, 4.0, 3.0]), Some(3.0));
        // n = 8: drops two at each end.
        assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 80.0]), Some(4.5));
        // n < 4 drops nothing.
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), Some(3.0));
        assert_eq!(iqm(&[]), None);
    }

    #[test]
    fn quantiles_interpolate_as_numpy_does() {
        let v = [1.0, 2.0, 3.0, 4.0];
        // numpy.quantile([1, 2, 3, 4], [0.025, 0.5, 0.975]) = [1.075, 2.5, 3.925]
        for (q, want) in [
            (0.025, 1.075),
            (0.5, 2.5),
            (0.975, 3.925),
            (0.0, 1.0),
            (1.0, 4.0),
        ] {
            assert!((quantile_sorted(&v, q) - want).abs() < 1e-12, "{q}");
        }
    }

    #[test]
    fn a_bootstrap_interval_is_seeded_covers_the_mean_and_narrows_with_seeds() {
        let b = Bootstrap::default();
        let few = [90.0, 95.0, 80.0];
        let ci = mean_ci(&few, &b).unwrap();
        assert_eq!(Some(ci), mean_ci(&few, &b), "same seed, same interval");
        // With three scores the 2.5 % tails are the all-lowest and all-highest resamples (1/27 each), whatever
        // the seed; with six distinct ones the seed shows.
        let six = [90.0, 95.0, 80.0, 70.0, 99.0, 85.0];
        assert_ne!(
            mean_ci(&six, &b),
            mean_ci(&six, &Bootstrap { seed: 1, ..b })
        );
        let m = mean(&few).unwrap();
        assert!(
            ci.lo <= m && m <= ci.hi && ci.lo >= 80.0 && ci.hi <= 95.0,
            "{ci:?}"
        );
        let many: Vec<f64> = (0..30).map(|i| [90.0, 95.0, 80.0][i % 3]).collect();
        let narrow = mean_ci(&many, &b).unwrap();
        assert!(
            narrow.hi - narrow.lo < ci.hi - ci.lo,
            "{narrow:?} vs {ci:?}"
        );
        // One seed: nothing to resample, a point.
        assert_eq!(mean_ci(&[7.0], &b), Some(Interval { lo: 7.0, hi: 7.0 }));
        assert_eq!(mean_ci(&[], &b), None);
        assert_eq!(mean_ci(&few, &Bootstrap { level: 1.0, ..b }), None);
    }

    #[test]
    fn a_difference_gives_held_did_not_hold_or_inconclusive() {
        let b = Bootstrap::default();
        let tag = [92.0, 95.0, 90.0, 94.0, 93.0];
        let sac = [20.0, -1.0, 60.0, 5.0, 30.0];
        let d = difference_ci(&tag, &sac, &b).unwrap();
        assert_eq!(d.verdict(), Verdict::Held, "{d:?}");
        assert_eq!(
            difference_ci(&sac, &tag, &b).unwrap().verdict(),
            Verdict::DidNotHold
        );
        let close = [91.0, 96.0, 89.0, 95.0, 92.0];
        assert_eq!(
            difference_ci(&tag, &close, &b).unwrap().verdict(),
            Verdict::Inconclusive
        );
    }

    #[test]
    fn the_probability_of_improvement_counts_wins_and_half_ties() {
        assert_eq!(
            probability_of_improvement(&[2.0, 3.0], &[1.0, 2.0]),
            Some(0.875)
        );
        assert_eq!(probability_of_improvement(&[1.0], &[1.0]), Some(0.5));
        assert_eq!(probability_of_improvement(&[0.0, 0.0], &[1.0]), Some(0.0));
        assert_eq!(probability_of_improvement(&[], &[1.0]), None);
    }
}
