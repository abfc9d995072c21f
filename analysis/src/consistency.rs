//! Per-participant consistency on one word pair: correlation of a participant's own scale values
//! with the group's, and circular triads. Computed from the judgement rows and the group's scale
//! values alone, so the methods in `scheffe` can report it without depending on anything built
//! on top of the analysis.

use serde::Serialize;

/// How one participant's judgements of one word pair relate to the group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParticipantConsistency {
    /// Participant id.
    pub participant: String,
    /// Pearson correlation of the participant's own scale values (their row sums, x_i.l − x_.il
    /// or the folded x_i.l) with the group's α̂; `None` when either is constant.
    pub correlation_with_group: Option<f64>,
    /// Circular triads i > j > k > i among the participant's strict pairwise preferences
    /// (pairs judged in both orders are summed; ties are not counted).
    pub circular_triads: usize,
    /// The most circular triads possible for the stimuli shown: t(t²−1)/24 (t odd) or
    /// t(t²−4)/24 (t even).
    pub max_circular_triads: usize,
    /// Flagged when the correlation is below 0.2 or more than a quarter of the possible
    /// triads are circular: look at this participant's data before trusting them.
    pub flagged: bool,
}

fn pearson(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    (va > 0.0 && vb > 0.0).then(|| cov / (va * vb).sqrt())
}

/// Consistency of every participant on one word pair. `rows` are (participant, first, second,
/// rating) in local indices, `alpha` the group's scale values of the t shown stimuli.
pub(crate) fn participant_consistency(
    names: &[String],
    t: usize,
    rows: &[(u32, u32, u32, i32)],
    alpha: &[f64],
) -> Vec<ParticipantConsistency> {
    let n = names.len();
    // preference[(l·t + i)·t + j] = Σ ratings of i over j (antisymmetric).
    let mut preference = vec![0i32; n * t * t];
    for &(l, i, j, r) in rows {
        let (l, i, j) = (l as usize, i as usize, j as usize);
        preference[(l * t + i) * t + j] += r;
        preference[(l * t + j) * t + i] -= r;
    }
    let max_triads = if t % 2 == 1 {
        t * (t * t - 1) / 24
    } else {
        t * (t * t - 4) / 24
    };
    let words = t.div_ceil(64);
    (0..n)
        .map(|l| {
            let p = &preference[l * t * t..(l + 1) * t * t];
            let own: Vec<f64> = (0..t)
                .map(|i| p[i * t..(i + 1) * t].iter().map(|&v| f64::from(v)).sum())
                .collect();
            let correlation = pearson(&own, alpha);
            // Bitsets: beats[i] = {j : i strictly preferred to j}, beaten[i] = {j : j over i}.
            // A cyclic triad i→j→k→i is counted once from each of its three vertices.
            let mut beats = vec![0u64; t * words];
            let mut beaten = vec![0u64; t * words];
            for i in 0..t {
                for j in 0..t {
                    if p[i * t + j] > 0 {
                        beats[i * words + j / 64] |= 1 << (j % 64);
                        beaten[j * words + i / 64] |= 1 << (i % 64);
                    }
                }
            }
            let mut count = 0usize;
            for i in 0..t {
                for j in 0..t {
                    if p[i * t + j] > 0 {
                        count += (0..words)
                            .map(|w| {
                                (beats[j * words + w] & beaten[i * words + w]).count_ones() as usize
                            })
                            .sum::<usize>();
                    }
                }
            }
            let triads = count / 3;
            let flagged =
                correlation.is_some_and(|c| c < 0.2) || (max_triads > 0 && triads * 4 > max_triads);
            ParticipantConsistency {
                participant: names[l].clone(),
                correlation_with_group: correlation,
                circular_triads: triads,
                max_circular_triads: max_triads,
                flagged,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn bitset_triad_count_equals_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for t in [3usize, 7, 70] {
            let mut rows = Vec::new();
            for i in 0..t as u32 {
                for j in i + 1..t as u32 {
                    rows.push((0, i, j, rng.random_range(-2..=2)));
                }
            }
            let alpha = vec![0.0; t];
            let got = participant_consistency(&["p".into()], t, &rows, &alpha)[0].circular_triads;
            let mut p = vec![0i32; t * t];
            for &(_, i, j, r) in &rows {
                p[i as usize * t + j as usize] += r;
                p[j as usize * t + i as usize] -= r;
            }
            let beats = |a: usize, b: usize| p[a * t + b] > 0;
            let mut brute = 0;
            for i in 0..t {
                for j in i + 1..t {
                    for k in j + 1..t {
                        if (beats(i, j) && beats(j, k) && beats(k, i))
                            || (beats(j, i) && beats(k, j) && beats(i, k))
                        {
                            brute += 1;
                        }
                    }
                }
            }
            assert_eq!(got, brute, "t = {t}");
        }
    }
}
