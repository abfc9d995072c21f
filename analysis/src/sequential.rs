//! Sequential (type I) sums of squares by Gram–Schmidt with re-orthogonalisation.
//!
//! Terms are added in order; each column is orthogonalised against every column kept so far
//! (twice — "twice is enough", Giraud et al. 2005) and dropped when what remains is below
//! 1e-9 of its norm, i.e. when it lies in the span of earlier columns. The term's SS is the
//! squared length of the projection of the current residual on its kept columns and its df is
//! the number kept, so rank deficiencies (a missing cell, a term confounded with an earlier one)
//! lower the df instead of producing garbage.

pub(crate) struct SequentialFit {
    basis: Vec<Vec<f64>>,
    residual: Vec<f64>,
}

/// A term's contribution.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TermFit {
    pub(crate) ss: f64,
    pub(crate) df: usize,
}

const DROP_TOLERANCE: f64 = 1e-9;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl SequentialFit {
    pub(crate) fn new(y: Vec<f64>) -> Self {
        Self {
            basis: Vec::new(),
            residual: y,
        }
    }

    /// Adds a term given by its columns (each of length = number of rows).
    pub(crate) fn add_term(&mut self, columns: impl IntoIterator<Item = Vec<f64>>) -> TermFit {
        let mut ss = 0.0;
        let mut df = 0;
        for mut v in columns {
            let norm0 = dot(&v, &v).sqrt();
            if norm0 == 0.0 {
                continue;
            }
            for _pass in 0..2 {
                for q in &self.basis {
                    let c = dot(q, &v);
                    if c != 0.0 {
                        v.iter_mut().zip(q).for_each(|(x, qi)| *x -= c * qi);
                    }
                }
            }
            let norm = dot(&v, &v).sqrt();
            if norm <= DROP_TOLERANCE * norm0 {
                continue;
            }
            v.iter_mut().for_each(|x| *x /= norm);
            let c = dot(&v, &self.residual);
            self.residual
                .iter_mut()
                .zip(&v)
                .for_each(|(r, qi)| *r -= c * qi);
            ss += c * c;
            df += 1;
            self.basis.push(v);
        }
        TermFit { ss, df }
    }

    /// Residual sum of squares after every term so far.
    pub(crate) fn residual_ss(&self) -> f64 {
        dot(&self.residual, &self.residual)
    }

    /// Number of kept columns (the model's rank).
    pub(crate) fn rank(&self) -> usize {
        self.basis.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn redundant_columns_are_dropped_and_ss_partition_the_total() {
        let y = vec![1.0, 2.0, 4.0, 8.0];
        let mut fit = SequentialFit::new(y.clone());
        let a = fit.add_term([vec![1.0; 4]]);
        // Second term repeats the first column and adds a linear trend.
        let b = fit.add_term([vec![2.0; 4], vec![0.0, 1.0, 2.0, 3.0]]);
        assert_eq!((a.df, b.df, fit.rank()), (1, 1, 2));
        // Mean term: n·ȳ² = 4·3.75².
        assert!((a.ss - 4.0 * 3.75f64.powi(2)).abs() < 1e-12);
        let total: f64 = y.iter().map(|v| v * v).sum();
        assert!((a.ss + b.ss + fit.residual_ss() - total).abs() < 1e-12);
    }
}
