//! The statistics of the study report: means with 95% confidence intervals (+-1.96 standard
//! errors), Welch's t-test, the Mann-Whitney U test (normal approximation with tie and
//! continuity corrections), effect sizes, and PCA of standardised traits. The distributions
//! come from statrs and the eigendecomposition from nalgebra; the tests hold SciPy's values.

/// Mean, sample standard deviation, standard error and the 95% interval of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Sample size.
    pub n: usize,
    /// Mean (NaN for an empty sample).
    pub mean: f64,
    /// Sample standard deviation (n - 1; 0 for n < 2).
    pub sd: f64,
    /// Standard error of the mean.
    pub se: f64,
    /// mean - 1.96 se.
    pub ci_low: f64,
    /// mean + 1.96 se.
    pub ci_high: f64,
}

/// The median of a sample (None when empty).
pub fn median(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// The `q` quantile of a sample (0 <= q <= 1), interpolated linearly between order statistics
/// (Hyndman and Fan's type 7, NumPy's and R's default); None when empty.
pub fn quantile(xs: &[f64], q: f64) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    Some(v[lo] + (h - lo as f64) * (v[hi] - v[lo]))
}

/// Spearman's rank correlation: Pearson's correlation of the average ranks (ties handled as
/// SciPy's `spearmanr` does). None for fewer than 2 pairs, unequal lengths or a constant sample.
pub fn spearman(xs: &[f64], ys: &[f64]) -> Option<f64> {
    if xs.len() != ys.len() || xs.len() < 2 {
        return None;
    }
    let (a, b) = (ranks(xs), ranks(ys));
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let mut sab = 0.0;
    let mut saa = 0.0;
    let mut sbb = 0.0;
    for (x, y) in a.iter().zip(&b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    (saa > 0.0 && sbb > 0.0).then(|| sab / (saa * sbb).sqrt())
}

/// Summarises a sample.
pub fn summary(xs: &[f64]) -> Summary {
    let n = xs.len();
    let mean = if n == 0 {
        f64::NAN
    } else {
        xs.iter().sum::<f64>() / n as f64
    };
    let sd = if n < 2 {
        0.0
    } else {
        (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    };
    let se = if n == 0 {
        f64::NAN
    } else {
        sd / (n as f64).sqrt()
    };
    Summary {
        n,
        mean,
        sd,
        se,
        ci_low: mean - 1.96 * se,
        ci_high: mean + 1.96 * se,
    }
}

/// The result of a two-sample test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Test {
    /// The statistic (t, or U of the first sample).
    pub statistic: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// Effect size: Cohen's d for the t-test, the rank-biserial correlation for U.
    pub effect: f64,
}

/// Two-sided p-value of Student's t with `df` degrees of freedom (statrs).
pub fn t_two_sided(t: f64, df: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    match StudentsT::new(0.0, 1.0, df) {
        Ok(d) => 2.0 * d.sf(t.abs()),
        Err(_) => f64::NAN,
    }
}

/// The standard normal CDF (statrs).
pub fn normal_cdf(z: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal};
    Normal::standard().cdf(z)
}

/// Welch's t-test of the means of `a` and `b`; effect = Cohen's d (pooled sd). NaN p when a
/// sample has fewer than 2 values or both have no variance.
pub fn welch(a: &[f64], b: &[f64]) -> Test {
    let (sa, sb) = (summary(a), summary(b));
    let (va, vb) = (sa.sd * sa.sd / sa.n as f64, sb.sd * sb.sd / sb.n as f64);
    let t = (sa.mean - sb.mean) / (va + vb).sqrt();
    let df = (va + vb).powi(2) / (va * va / (sa.n as f64 - 1.0) + vb * vb / (sb.n as f64 - 1.0));
    let pooled = (((sa.n - 1) as f64 * sa.sd * sa.sd + (sb.n - 1) as f64 * sb.sd * sb.sd)
        / (sa.n + sb.n - 2) as f64)
        .sqrt();
    let ok = sa.n >= 2 && sb.n >= 2 && (va + vb) > 0.0;
    Test {
        statistic: if ok { t } else { f64::NAN },
        p: if ok { t_two_sided(t, df) } else { f64::NAN },
        effect: if pooled > 0.0 {
            (sa.mean - sb.mean) / pooled
        } else {
            f64::NAN
        },
    }
}

/// Average ranks (1-based) of `values`, ties sharing their mean rank.
fn ranks(values: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..values.len()).collect();
    idx.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
    let mut r = vec![0.0; values.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && values[idx[j + 1]] == values[idx[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            r[idx[k]] = rank;
        }
        i = j + 1;
    }
    r
}

/// The Mann-Whitney U test (two-sided, normal approximation with tie and continuity
/// corrections); statistic = U of `a`, effect = rank-biserial correlation 2U/(n1 n2) - 1.
pub fn mann_whitney(a: &[f64], b: &[f64]) -> Test {
    let (n1, n2) = (a.len() as f64, b.len() as f64);
    if a.is_empty() || b.is_empty() {
        return Test {
            statistic: f64::NAN,
            p: f64::NAN,
            effect: f64::NAN,
        };
    }
    let all: Vec<f64> = a.iter().chain(b).copied().collect();
    let r = ranks(&all);
    let r1: f64 = r[..a.len()].iter().sum();
    let u1 = r1 - n1 * (n1 + 1.0) / 2.0;
    let n = n1 + n2;
    // Tie correction: sum of t^3 - t over tied groups.
    let mut sorted = all.clone();
    sorted.sort_by(f64::total_cmp);
    let mut ties = 0.0;
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j + 1 < sorted.len() && sorted[j + 1] == sorted[i] {
            j += 1;
        }
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    let mu = n1 * n2 / 2.0;
    let sigma = (n1 * n2 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)))).sqrt();
    let p = if sigma > 0.0 {
        let z = ((u1 - mu).abs() - 0.5).max(0.0) / sigma;
        (2.0 * (1.0 - normal_cdf(z))).min(1.0)
    } else {
        1.0
    };
    Test {
        statistic: u1,
        p,
        effect: 2.0 * u1 / (n1 * n2) - 1.0,
    }
}

/// A principal component analysis of standardised columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    /// Eigenvalues of the correlation matrix, largest first.
    pub eigenvalues: Vec<f64>,
    /// The share of the total variance each component explains.
    pub explained: Vec<f64>,
    /// Loadings: `loadings[c][j]` is column j's weight in component c (unit vectors; the
    /// largest-magnitude weight of each is positive).
    pub loadings: Vec<Vec<f64>>,
    /// Each row's scores on the components.
    pub scores: Vec<Vec<f64>>,
}

/// PCA of `rows` (each a vector of the same length): columns standardised to mean 0 and
/// (sample) sd 1; a constant column is left at 0.
pub fn pca(rows: &[Vec<f64>]) -> Pca {
    let p = rows.first().map_or(0, Vec::len);
    let n = rows.len();
    let cols: Vec<Summary> = (0..p)
        .map(|j| summary(&rows.iter().map(|r| r[j]).collect::<Vec<_>>()))
        .collect();
    let z: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            (0..p)
                .map(|j| {
                    if cols[j].sd > 0.0 {
                        (r[j] - cols[j].mean) / cols[j].sd
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let mut m = vec![vec![0.0; p]; p];
    for i in 0..p {
        for j in 0..p {
            m[i][j] = z.iter().map(|r| r[i] * r[j]).sum::<f64>() / (n.max(2) - 1) as f64;
        }
    }
    let (values, vectors) = symmetric_eigen(&m);
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
    let total: f64 = values.iter().sum();
    let loadings: Vec<Vec<f64>> = order
        .iter()
        .map(|&k| {
            let mut v: Vec<f64> = (0..p).map(|j| vectors[j][k]).collect();
            let big = v
                .iter()
                .copied()
                .fold(0.0f64, |a, x| if x.abs() > a.abs() { x } else { a });
            if big < 0.0 {
                v.iter_mut().for_each(|x| *x = -*x);
            }
            v
        })
        .collect();
    let scores = z
        .iter()
        .map(|r| {
            loadings
                .iter()
                .map(|l| l.iter().zip(r).map(|(a, b)| a * b).sum())
                .collect()
        })
        .collect();
    let eigenvalues: Vec<f64> = order.iter().map(|&k| values[k]).collect();
    Pca {
        explained: eigenvalues
            .iter()
            .map(|v| if total > 0.0 { v / total } else { 0.0 })
            .collect(),
        eigenvalues,
        loadings,
        scores,
    }
}

/// Eigenvalues and eigenvectors (`vectors[row][k]` is eigenvector k's row-th element) of a
/// symmetric matrix (nalgebra's symmetric eigendecomposition).
fn symmetric_eigen(a: &[Vec<f64>]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    let m = nalgebra::DMatrix::from_fn(n, n, |i, j| a[i][j]);
    let e = m.symmetric_eigen();
    let vectors = (0..n)
        .map(|i| (0..n).map(|k| e.eigenvectors[(i, k)]).collect())
        .collect();
    (e.eigenvalues.iter().copied().collect(), vectors)
}

#[cfg(test)]
mod tests {
    //! Reference values computed with SciPy 1.17.1 / NumPy (`scipy.stats.ttest_ind(...,
    //! equal_var=False)`, `scipy.stats.mannwhitneyu(..., method="asymptotic")`,
    //! `2 * scipy.stats.t.sf`, `numpy.linalg.eigh` of the correlation matrix).
    use super::*;

    const A: [f64; 6] = [1.2, 2.4, 3.1, 2.2, 4.8, 3.3];
    const B: [f64; 7] = [2.9, 4.1, 3.8, 5.5, 4.4, 6.0, 5.1];

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    #[test]
    fn the_median_of_odd_and_even_samples() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn summary_and_interval() {
        let s = summary(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.mean, 2.5);
        assert!(close(s.sd, (5.0f64 / 3.0).sqrt(), 1e-15));
        assert!(close(s.ci_high - s.mean, 1.96 * s.sd / 2.0, 1e-15));
        assert!(summary(&[]).mean.is_nan());
        assert_eq!(summary(&[3.0]).sd, 0.0);
    }

    #[test]
    fn t_distribution_matches_scipy() {
        assert!(close(t_two_sided(2.5, 7.3), 0.03965023466560043, 1e-10));
        let n = normal_cdf(1.96);
        // statrs's erfc agrees with SciPy's to about 1e-12 (relative).
        assert!(close(n, 0.9750021048517795, 1e-11), "{n}");
    }

    #[test]
    fn welch_matches_scipy() {
        let t = welch(&A, &B);
        assert!(
            close(t.statistic, -2.6717048948013966, 1e-12),
            "{}",
            t.statistic
        );
        assert!(close(t.p, 0.023244892290976434, 1e-9), "{}", t.p);
        assert!(t.effect < 0.0);
        assert!(welch(&[1.0], &B).p.is_nan());
    }

    #[test]
    fn mann_whitney_matches_scipy() {
        let u = mann_whitney(&A, &B);
        assert_eq!(u.statistic, 6.0);
        assert!(close(u.p, 0.03831876314941356, 1e-9), "{}", u.p);
        let u = mann_whitney(
            &[1.0, 2.0, 2.0, 3.0, 3.0, 3.0, 4.0],
            &[2.0, 3.0, 4.0, 4.0, 5.0, 5.0],
        );
        assert_eq!(u.statistic, 8.5);
        assert!(close(u.p, 0.07826242947714618, 1e-9), "{}", u.p);
        assert!((-1.0..=1.0).contains(&u.effect));
    }

    #[test]
    fn pca_matches_numpy() {
        let rows = vec![
            vec![2.5, 2.4, 1.0],
            vec![0.5, 0.7, 2.0],
            vec![2.2, 2.9, 0.5],
            vec![1.9, 2.2, 1.5],
            vec![3.1, 3.0, 0.2],
            vec![2.3, 2.7, 1.1],
            vec![2.0, 1.6, 1.9],
            vec![1.0, 1.1, 2.5],
        ];
        let p = pca(&rows);
        for (got, want) in
            p.eigenvalues
                .iter()
                .zip([2.7839151841888077, 0.15823422110986043, 0.05785059470133221])
        {
            assert!(close(*got, want, 1e-10), "{got} vs {want}");
        }
        for (got, want) in
            p.loadings[0]
                .iter()
                .zip([0.5723009918925215, 0.587880001400828, -0.5717243029920963])
        {
            assert!(close(*got, want, 1e-9), "{got} vs {want}");
        }
        assert!(close(p.explained.iter().sum::<f64>(), 1.0, 1e-12));
        // Scores of standardised data: mean 0 on every component.
        let mean0: f64 = p.scores.iter().map(|s| s[0]).sum::<f64>() / rows.len() as f64;
        assert!(mean0.abs() < 1e-12);
    }
}
