//! The quality knob: named presets trading cost for accuracy.

use std::fmt;
use std::str::FromStr;

/// A named quality preset (`draft`, `standard`, `reference`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    Draft,
    Standard,
    Reference,
}

/// What a preset sets.
///
/// Resolution follows the bending length c: edges of `edge_per_bending_length × c`, coarsened
/// only when that would exceed `max_vertices`. Substeps: at least `min_substeps_per_s`, and
/// enough that h·ω ≤ `bend_h_omega` for the stiffest bending stencil (ω² = k·Σ wᵢKᵢ²). With one
/// Gauss–Seidel iteration per substep, bending whose local frequency is not resolved by the
/// substep comes out far too soft (measured: a 1 mm grid at 2400 substeps/s, h·ω ≈ 8, droops
/// like a chain), so the substep follows the bending, up to `max_substeps_per_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PresetSettings {
    pub min_substeps_per_s: f64,
    pub max_substeps_per_s: f64,
    pub bend_h_omega: f64,
    pub iterations: u32,
    /// Extra stretch-only sweeps per substep (see `SolverSettings::stretch_sweeps`).
    pub stretch_sweeps: u32,
    /// Direct chain solves per substep along the columns and across the rows (see
    /// `SolverSettings::along_solves`).
    pub along_solves: u32,
    pub across_solves: u32,
    /// Direct bending solves per substep (see `SolverSettings::bend_solves`) wherever the
    /// substep resolves the bending too; where it does not, a scene gets one at any preset.
    /// The reference preset solves its bending directly everywhere: one sweep per substep at
    /// its aim h·ω = 0.1 leaves the bending slightly soft (a cantilever +0.08° at edge 0.1c
    /// against +0.005° at 0.2c, so the error grew under refinement; with the solve −0.004°
    /// and −0.030°), for ≈ 17 % more work per substep.
    pub bend_solves: u32,
    pub edge_per_bending_length: f64,
    pub max_vertices: usize,
}

impl Preset {
    pub const ALL: [Preset; 3] = [Preset::Draft, Preset::Standard, Preset::Reference];

    pub fn settings(self) -> PresetSettings {
        match self {
            Preset::Draft => PresetSettings {
                min_substeps_per_s: 240.0,
                max_substeps_per_s: 2_000.0,
                bend_h_omega: 1.0,
                iterations: 1,
                stretch_sweeps: 0,
                along_solves: 2,
                across_solves: 1,
                bend_solves: 0,
                edge_per_bending_length: 1.0,
                max_vertices: 2_500,
            },
            Preset::Standard => PresetSettings {
                min_substeps_per_s: 480.0,
                max_substeps_per_s: 5_000.0,
                bend_h_omega: 0.5,
                iterations: 1,
                stretch_sweeps: 0,
                along_solves: 2,
                across_solves: 1,
                bend_solves: 0,
                edge_per_bending_length: 0.5,
                max_vertices: 6_000,
            },
            Preset::Reference => PresetSettings {
                min_substeps_per_s: 2_400.0,
                max_substeps_per_s: 100_000.0,
                bend_h_omega: 0.1,
                iterations: 1,
                stretch_sweeps: 0,
                along_solves: 2,
                across_solves: 1,
                bend_solves: 1,
                edge_per_bending_length: 0.2,
                max_vertices: 40_000,
            },
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Preset::Draft => "draft",
            Preset::Standard => "standard",
            Preset::Reference => "reference",
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The name was not one of the presets.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown preset `{name}` (expected draft, standard or reference)")]
pub struct UnknownPreset {
    pub name: String,
}

impl FromStr for Preset {
    type Err = UnknownPreset;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPreset { name: s.to_owned() })
    }
}
