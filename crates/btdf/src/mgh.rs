//! Moré–Garbow–Hillstrom test problems (ACM TOMS 7(1), 1981) used to validate [`crate::lm`]:
//! residuals, analytic Jacobians, standard starting points and published minima of F = Σ r².

use crate::lm::LeastSquares;

/// A test problem from the MGH set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MghProblem {
    Rosenbrock,
    FreudensteinRoth,
    PowellSingular,
    BrownBadlyScaled,
    Bard,
    Meyer,
    Box3d,
}

const BARD_Y: [f64; 15] = [
    0.14, 0.18, 0.22, 0.25, 0.29, 0.32, 0.35, 0.39, 0.37, 0.58, 0.73, 0.96, 1.34, 2.10, 4.39,
];
const MEYER_Y: [f64; 16] = [
    34780.0, 28610.0, 23650.0, 19630.0, 16370.0, 13720.0, 11540.0, 9744.0, 8261.0, 7030.0, 6005.0,
    5147.0, 4427.0, 3820.0, 3307.0, 2872.0,
];

impl MghProblem {
    pub const ALL: [Self; 7] = [
        Self::Rosenbrock,
        Self::FreudensteinRoth,
        Self::PowellSingular,
        Self::BrownBadlyScaled,
        Self::Bard,
        Self::Meyer,
        Self::Box3d,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Rosenbrock => "Rosenbrock",
            Self::FreudensteinRoth => "Freudenstein-Roth",
            Self::PowellSingular => "Powell singular",
            Self::BrownBadlyScaled => "Brown badly scaled",
            Self::Bard => "Bard",
            Self::Meyer => "Meyer",
            Self::Box3d => "Box 3-D",
        }
    }

    /// The standard starting point.
    pub fn start(self) -> Vec<f64> {
        match self {
            Self::Rosenbrock => vec![-1.2, 1.0],
            Self::FreudensteinRoth => vec![0.5, -2.0],
            Self::PowellSingular => vec![3.0, -1.0, 0.0, 1.0],
            Self::BrownBadlyScaled => vec![1.0, 1.0],
            Self::Bard => vec![1.0, 1.0, 1.0],
            Self::Meyer => vec![0.02, 4000.0, 250.0],
            Self::Box3d => vec![0.0, 10.0, 20.0],
        }
    }

    /// Published minima of F = Σ r² (global first). Freudenstein–Roth has a local minimum
    /// 48.9842… at (11.41…, −0.8968…), reached by MINPACK from the standard start.
    pub fn known_minima(self) -> &'static [f64] {
        match self {
            Self::Rosenbrock | Self::PowellSingular | Self::BrownBadlyScaled | Self::Box3d => {
                &[0.0]
            }
            Self::FreudensteinRoth => &[0.0, 48.984_253_679_24],
            Self::Bard => &[8.214_877_306_578_5e-3, 17.428_634_987_7],
            Self::Meyer => &[87.945_855_170_6],
        }
    }

    /// Value of F at the published minimiser, for scale in relative comparisons.
    pub fn scale(self) -> f64 {
        match self {
            Self::Meyer => 87.9,
            _ => 1.0,
        }
    }
}

/// An MGH problem as a [`LeastSquares`]; `analytic = false` hides the Jacobian so the solver
/// uses finite differences.
#[derive(Debug, Clone, Copy)]
pub struct Mgh {
    pub problem: MghProblem,
    pub analytic: bool,
}

impl LeastSquares for Mgh {
    fn n_params(&self) -> usize {
        self.problem.start().len()
    }

    fn n_residuals(&self) -> usize {
        match self.problem {
            MghProblem::Rosenbrock | MghProblem::FreudensteinRoth => 2,
            MghProblem::PowellSingular => 4,
            MghProblem::BrownBadlyScaled => 3,
            MghProblem::Bard => 15,
            MghProblem::Meyer => 16,
            MghProblem::Box3d => 10,
        }
    }

    fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()> {
        match self.problem {
            MghProblem::Rosenbrock => {
                r[0] = 10.0 * (x[1] - x[0] * x[0]);
                r[1] = 1.0 - x[0];
            }
            MghProblem::FreudensteinRoth => {
                r[0] = -13.0 + x[0] + ((5.0 - x[1]) * x[1] - 2.0) * x[1];
                r[1] = -29.0 + x[0] + ((x[1] + 1.0) * x[1] - 14.0) * x[1];
            }
            MghProblem::PowellSingular => {
                r[0] = x[0] + 10.0 * x[1];
                r[1] = 5f64.sqrt() * (x[2] - x[3]);
                r[2] = (x[1] - 2.0 * x[2]).powi(2);
                r[3] = 10f64.sqrt() * (x[0] - x[3]).powi(2);
            }
            MghProblem::BrownBadlyScaled => {
                r[0] = x[0] - 1e6;
                r[1] = x[1] - 2e-6;
                r[2] = x[0] * x[1] - 2.0;
            }
            MghProblem::Bard => {
                for (i, y) in BARD_Y.iter().enumerate() {
                    let u = (i + 1) as f64;
                    let v = 16.0 - u;
                    let w = u.min(v);
                    let d = v * x[1] + w * x[2];
                    if d == 0.0 {
                        return None;
                    }
                    r[i] = y - (x[0] + u / d);
                }
            }
            MghProblem::Meyer => {
                for (i, y) in MEYER_Y.iter().enumerate() {
                    let t = 45.0 + 5.0 * (i + 1) as f64;
                    r[i] = x[0] * (x[1] / (t + x[2])).exp() - y;
                }
            }
            MghProblem::Box3d => {
                for (i, ri) in r.iter_mut().enumerate() {
                    let t = 0.1 * (i + 1) as f64;
                    *ri = (-t * x[0]).exp()
                        - (-t * x[1]).exp()
                        - x[2] * ((-t).exp() - (-10.0 * t).exp());
                }
            }
        }
        Some(())
    }

    fn jacobian(&self, x: &[f64], j: &mut [f64]) -> Option<()> {
        if !self.analytic {
            return None;
        }
        let n = self.n_params();
        match self.problem {
            MghProblem::Rosenbrock => {
                j.copy_from_slice(&[-20.0 * x[0], 10.0, -1.0, 0.0]);
            }
            MghProblem::FreudensteinRoth => {
                let y = x[1];
                j.copy_from_slice(&[
                    1.0,
                    10.0 * y - 3.0 * y * y - 2.0,
                    1.0,
                    3.0 * y * y + 2.0 * y - 14.0,
                ]);
            }
            MghProblem::PowellSingular => {
                let a = 2.0 * (x[1] - 2.0 * x[2]);
                let b = 2.0 * 10f64.sqrt() * (x[0] - x[3]);
                let s5 = 5f64.sqrt();
                j.copy_from_slice(&[
                    1.0,
                    10.0,
                    0.0,
                    0.0, //
                    0.0,
                    0.0,
                    s5,
                    -s5, //
                    0.0,
                    a,
                    -2.0 * a,
                    0.0, //
                    b,
                    0.0,
                    0.0,
                    -b,
                ]);
            }
            MghProblem::BrownBadlyScaled => {
                j.copy_from_slice(&[1.0, 0.0, 0.0, 1.0, x[1], x[0]]);
            }
            MghProblem::Bard => {
                for i in 0..15 {
                    let u = (i + 1) as f64;
                    let v = 16.0 - u;
                    let w = u.min(v);
                    let d = v * x[1] + w * x[2];
                    j[i * n] = -1.0;
                    j[i * n + 1] = u * v / (d * d);
                    j[i * n + 2] = u * w / (d * d);
                }
            }
            MghProblem::Meyer => {
                for i in 0..16 {
                    let t = 45.0 + 5.0 * (i + 1) as f64;
                    let e = (x[1] / (t + x[2])).exp();
                    j[i * n] = e;
                    j[i * n + 1] = x[0] * e / (t + x[2]);
                    j[i * n + 2] = -x[0] * e * x[1] / (t + x[2]).powi(2);
                }
            }
            MghProblem::Box3d => {
                for i in 0..10 {
                    let t = 0.1 * (i + 1) as f64;
                    j[i * n] = -t * (-t * x[0]).exp();
                    j[i * n + 1] = t * (-t * x[1]).exp();
                    j[i * n + 2] = -((-t).exp() - (-10.0 * t).exp());
                }
            }
        }
        Some(())
    }
}
