//! Scheffé designs and per-participant schedules.
//!
//! Which pairs a participant judges (`design_pairs`), in which order (`arrange`):
//!
//! - **Ura**: all t(t−1) ordered pairs, every participant.
//! - **Nakaya**: every unordered pair once. Its side is fixed by a balanced circulant
//!   tournament over a seeded relabelling of the stimuli (each stimulus is first ⌊(t−1)/2⌋ or
//!   ⌈(t−1)/2⌉ times), and flipped for odd judge numbers: judges 2m and 2m+1 see every pair in
//!   opposite orders, so any even number of consecutively numbered judges is counterbalanced.
//! - **Original**: the t(t−1) ordered pairs, in a seeded order fixed by the experiment, are cut
//!   into B = ⌈t(t−1)/k⌉ blocks of k = `pairs_per_judge` consecutive pairs (the last may be
//!   shorter); judge number j gets block (j − 1) mod B. Any N = nB consecutively numbered judges
//!   therefore judge every ordered pair exactly n times: each unordered pair goes to 2n judges, n
//!   per order. With k = 1 this is Scheffé's one judgement per judge.
//! - **Haga**: the same with the t(t−1)/2 unordered pairs; replicate r = ⌊(j − 1)/B⌋ shows each
//!   pair in its base orientation when r is even and reversed when odd, so two consecutive
//!   replicates balance sides (Haga's model ignores order, this only avoids a systematic bias).
//!
//! The order of a participant's trials is shuffled by a generator seeded from (experiment seed,
//! participant id) and then arranged so that no stimulus appears in two consecutive trials
//! wherever a depth-first search finds such an order (it exists for t ≥ 6 with the full Ura or
//! Nakaya sets; for t ≤ 3 every two pairs share a stimulus).

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::error::ScheduleError;
use crate::experiment::{Experiment, Method};

/// An anonymous participant id: 1–64 letters, digits, `-`, `_`; trailing digits are the judge
/// number that the original, Nakaya and Haga designs deal pairs out by.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct ParticipantId(String);

impl ParticipantId {
    pub fn new(id: &str) -> Result<ParticipantId, ScheduleError> {
        let reason = if id.is_empty() {
            Some("must not be empty")
        } else if id.len() > 64 {
            Some("is longer than 64 characters")
        } else if !id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        {
            Some("has characters other than letters, digits, `-` and `_`")
        } else {
            None
        };
        match reason {
            Some(reason) => Err(ScheduleError::BadParticipantId {
                id: id.to_owned(),
                reason,
            }),
            None => Ok(ParticipantId(id.to_owned())),
        }
    }

    /// The id of the simulated or numbered participant `n`: `P001`, `P002`, …
    pub fn numbered(n: u64) -> ParticipantId {
        ParticipantId(format!("P{n:03}"))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The trailing digits as a number (`P07` → 7), if there are any.
    pub fn judge_number(&self) -> Option<u64> {
        let digits = self.0.len() - self.0.trim_end_matches(|c: char| c.is_ascii_digit()).len();
        // Up to 18 digits fit u64 without overflow.
        let tail = &self.0[self.0.len() - digits.min(18)..];
        tail.parse().ok()
    }
}

impl std::fmt::Display for ParticipantId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// One presented pair: stimulus indices into `Experiment::stimuli`, `first` shown first (left).
/// Every word pair is answered for every trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Trial {
    pub first: usize,
    pub second: usize,
}

impl Trial {
    fn shares_stimulus(self, other: Trial) -> bool {
        self.first == other.first
            || self.first == other.second
            || self.second == other.first
            || self.second == other.second
    }
}

/// A participant's trials in presentation order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Schedule {
    participant: ParticipantId,
    seed: u64,
    /// The judge number the pairs were dealt by (0 under Ura, which deals none).
    judge: u64,
    trials: Vec<Trial>,
    break_every: Option<u32>,
}

impl Schedule {
    /// The schedule of `participant` under the experiment's own seed.
    pub fn new(
        experiment: &Experiment,
        participant: &ParticipantId,
    ) -> Result<Schedule, ScheduleError> {
        Schedule::with_seed(experiment, experiment.seed(), participant)
    }

    /// The schedule under another randomisation seed (pure function of all three).
    pub fn with_seed(
        experiment: &Experiment,
        seed: u64,
        participant: &ParticipantId,
    ) -> Result<Schedule, ScheduleError> {
        let method = experiment.method();
        let judge = if method == Method::Ura {
            0
        } else {
            participant
                .judge_number()
                .ok_or_else(|| ScheduleError::NeedsJudgeNumber {
                    id: participant.to_string(),
                    method: method.name(),
                })?
        };
        Ok(Schedule::dealt(experiment, seed, participant, judge))
    }

    /// The schedule of `participant` dealt as judge number `judge`, under the experiment's
    /// seed: for a participant whose number was assigned (the server numbers ids without
    /// trailing digits in the order they enrol) instead of read from the id. Ura ignores the
    /// number, as [`Schedule::new`] does; an id whose trailing digits are `judge` gets the
    /// same schedule as from [`Schedule::new`].
    pub fn for_judge(experiment: &Experiment, participant: &ParticipantId, judge: u64) -> Schedule {
        let judge = if experiment.method() == Method::Ura {
            0
        } else {
            judge
        };
        Schedule::dealt(experiment, experiment.seed(), participant, judge)
    }

    fn dealt(
        experiment: &Experiment,
        seed: u64,
        participant: &ParticipantId,
        judge: u64,
    ) -> Schedule {
        let method = experiment.method();
        let pairs = design_pairs(
            method,
            experiment.stimuli().len(),
            judge,
            experiment.pairs_per_judge() as usize,
            seed,
        );
        let mut rng = participant_rng(seed, participant);
        let trials = arrange(pairs, &mut rng);
        Schedule {
            participant: participant.clone(),
            seed,
            judge,
            trials,
            break_every: experiment.break_every(),
        }
    }

    pub fn participant(&self) -> &ParticipantId {
        &self.participant
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// The judge number the pairs were dealt by (0 under Ura).
    pub fn judge(&self) -> u64 {
        self.judge
    }
    /// Whether the judge number was assigned rather than read from the id's trailing digits
    /// (a reader of the files cannot recompute the schedule from the id alone).
    pub fn judge_assigned(&self) -> bool {
        self.judge != 0 && self.participant.judge_number() != Some(self.judge)
    }
    pub fn trials(&self) -> &[Trial] {
        &self.trials
    }
    pub fn len(&self) -> usize {
        self.trials.len()
    }
    pub fn is_empty(&self) -> bool {
        self.trials.is_empty()
    }
    /// Whether a break is offered before trial `index` (0-based).
    pub fn break_before(&self, index: usize) -> bool {
        self.break_every
            .is_some_and(|n| index > 0 && index.is_multiple_of(n as usize))
    }
}

/// A generator that depends on nothing but (seed, tag, bytes): SHA-256 of the three, so
/// schedules are the same on every platform and for every build.
pub(crate) fn derived_rng(seed: u64, tag: &str, bytes: &[u8]) -> ChaCha8Rng {
    let mut hasher = Sha256::new();
    hasher.update(tag.as_bytes());
    hasher.update([0]);
    hasher.update(seed.to_le_bytes());
    hasher.update(bytes);
    ChaCha8Rng::from_seed(hasher.finalize().into())
}

fn participant_rng(seed: u64, participant: &ParticipantId) -> ChaCha8Rng {
    derived_rng(
        seed,
        "lacelab-schedule-order-v1",
        participant.as_str().as_bytes(),
    )
}

/// The (first, second) pairs judge `judge` gets under `method` with `t` stimuli, before
/// ordering (see the module docs). `judge` is ignored by Ura; `pairs_per_judge` is used only by
/// the original and Haga methods.
pub fn design_pairs(
    method: Method,
    t: usize,
    judge: u64,
    pairs_per_judge: usize,
    seed: u64,
) -> Vec<Trial> {
    match method {
        Method::Ura => ordered_pairs(t),
        Method::Nakaya => {
            let flip = judge % 2 == 1;
            base_oriented_pairs(t, seed)
                .into_iter()
                .map(|p| if flip { swap(p) } else { p })
                .collect()
        }
        Method::Original | Method::Haga => {
            let mut all = if method == Method::Original {
                ordered_pairs(t)
            } else {
                base_oriented_pairs(t, seed)
            };
            let mut rng = derived_rng(seed, "lacelab-design-deal-v1", method.name().as_bytes());
            all.shuffle(&mut rng);
            let k = pairs_per_judge.clamp(1, all.len().max(1));
            let n_blocks = all.len().div_ceil(k) as u64;
            if n_blocks == 0 {
                return Vec::new();
            }
            // Judge numbers start at 1; judge 0 wraps to the last block.
            let position = (judge + n_blocks - 1) % n_blocks;
            let replicate = judge.wrapping_sub(1) / n_blocks;
            let flip = method == Method::Haga && replicate % 2 == 1 && judge > 0;
            let start = position as usize * k;
            all[start..(start + k).min(all.len())]
                .iter()
                .map(|&p| if flip { swap(p) } else { p })
                .collect()
        }
    }
}

/// Number of judges in one replicate of the original/Haga design: after this many consecutive
/// judge numbers every pair of the design has been dealt out exactly once.
pub fn judges_per_replicate(method: Method, t: usize, pairs_per_judge: usize) -> usize {
    let n_pairs = match method {
        Method::Original | Method::Ura => t * t.saturating_sub(1),
        Method::Nakaya | Method::Haga => t * t.saturating_sub(1) / 2,
    };
    match method {
        Method::Original | Method::Haga => n_pairs.div_ceil(pairs_per_judge.max(1)),
        Method::Ura | Method::Nakaya => 1,
    }
}

fn swap(p: Trial) -> Trial {
    Trial {
        first: p.second,
        second: p.first,
    }
}

fn ordered_pairs(t: usize) -> Vec<Trial> {
    (0..t)
        .flat_map(|i| {
            (0..t).filter(move |&j| j != i).map(move |j| Trial {
                first: i,
                second: j,
            })
        })
        .collect()
}

/// Every unordered pair once, oriented by a circulant tournament on a seeded relabelling:
/// with labels a < b, a is first when (b − a) ≤ (t − 1)/2 (for even t and b − a = t/2, when
/// a < t/2). Each stimulus is first ⌊(t−1)/2⌋ or ⌈(t−1)/2⌉ times.
fn base_oriented_pairs(t: usize, seed: u64) -> Vec<Trial> {
    let mut label: Vec<usize> = (0..t).collect();
    label.shuffle(&mut derived_rng(
        seed,
        "lacelab-design-orient-v1",
        &(t as u64).to_le_bytes(),
    ));
    let mut pairs = Vec::with_capacity(t * t.saturating_sub(1) / 2);
    for i in 0..t {
        for j in i + 1..t {
            let (a, b) = (label[i].min(label[j]), label[i].max(label[j]));
            let d = b - a;
            let a_first = 2 * d < t || (2 * d == t && a < t / 2);
            let a_stim = if label[i] == a { i } else { j };
            let b_stim = if a_stim == i { j } else { i };
            pairs.push(if a_first {
                Trial {
                    first: a_stim,
                    second: b_stim,
                }
            } else {
                Trial {
                    first: b_stim,
                    second: a_stim,
                }
            });
        }
    }
    pairs
}

/// Shuffle, then order so that consecutive trials share no stimulus where the search finds a
/// way (depth-first, fewest-onward-choices first, bounded); otherwise a greedy order that
/// avoids repeats while it can.
fn arrange(mut pairs: Vec<Trial>, rng: &mut ChaCha8Rng) -> Vec<Trial> {
    pairs.shuffle(rng);
    hamiltonian_order(&pairs).unwrap_or_else(|| greedy_order(pairs))
}

/// Search budget (node visits) of the ordering; ~2 ms for the largest designs we meet.
const SEARCH_BUDGET: usize = 20_000;

fn hamiltonian_order(pairs: &[Trial]) -> Option<Vec<Trial>> {
    let n = pairs.len();
    if n <= 1 {
        return Some(pairs.to_vec());
    }
    let neighbours: Vec<Vec<usize>> = (0..n)
        .map(|a| {
            (0..n)
                .filter(|&b| b != a && !pairs[a].shares_stimulus(pairs[b]))
                .collect()
        })
        .collect();
    let mut budget = SEARCH_BUDGET;
    let mut used = vec![false; n];
    let mut path = Vec::with_capacity(n);
    for start in 0..n {
        path.clear();
        path.push(start);
        used[start] = true;
        if extend(&neighbours, &mut used, &mut path, &mut budget) {
            return Some(path.iter().map(|&k| pairs[k]).collect());
        }
        used[start] = false;
        if budget == 0 {
            return None;
        }
    }
    None
}

fn extend(
    neighbours: &[Vec<usize>],
    used: &mut [bool],
    path: &mut Vec<usize>,
    budget: &mut usize,
) -> bool {
    if path.len() == used.len() {
        return true;
    }
    if *budget == 0 {
        return false;
    }
    *budget -= 1;
    let last = *path.last().expect("path starts non-empty");
    let onward = |v: usize, used: &[bool]| neighbours[v].iter().filter(|&&w| !used[w]).count();
    let mut candidates: Vec<usize> = neighbours[last]
        .iter()
        .copied()
        .filter(|&v| !used[v])
        .collect();
    // Warnsdorff's rule; the stable sort keeps the shuffled order among ties.
    candidates.sort_by_key(|&v| onward(v, used));
    for v in candidates {
        used[v] = true;
        path.push(v);
        if extend(neighbours, used, path, budget) {
            return true;
        }
        path.pop();
        used[v] = false;
        if *budget == 0 {
            return false;
        }
    }
    false
}

fn greedy_order(mut remaining: Vec<Trial>) -> Vec<Trial> {
    let mut out: Vec<Trial> = Vec::with_capacity(remaining.len());
    while !remaining.is_empty() {
        let pick = out
            .last()
            .and_then(|&prev| remaining.iter().position(|p| !p.shares_stimulus(prev)))
            .unwrap_or(0);
        out.push(remaining.remove(pick));
    }
    out
}

/// Number of consecutive trials that share a stimulus.
pub fn adjacent_repeats(trials: &[Trial]) -> usize {
    trials
        .windows(2)
        .filter(|w| w[0].shares_stimulus(w[1]))
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashMap;

    fn schedule_pairs(method: Method, t: usize, judge: u64, k: usize, seed: u64) -> Vec<Trial> {
        let id = ParticipantId::numbered(judge);
        let mut rng = participant_rng(seed, &id);
        arrange(design_pairs(method, t, judge, k, seed), &mut rng)
    }

    fn counts(trials: impl IntoIterator<Item = Trial>) -> HashMap<(usize, usize), usize> {
        let mut map = HashMap::new();
        for p in trials {
            *map.entry((p.first, p.second)).or_insert(0) += 1;
        }
        map
    }

    #[test]
    fn judge_number_is_the_trailing_digits() {
        assert_eq!(
            ParticipantId::new("P07").expect("ok").judge_number(),
            Some(7)
        );
        assert_eq!(ParticipantId::new("anna").expect("ok").judge_number(), None);
        assert!(ParticipantId::new("a b").is_err());
        assert!(ParticipantId::new("").is_err());
        assert!(ParticipantId::new("../x").is_err());
    }

    #[test]
    fn bundled_schedule_is_ura_with_56_trials_and_no_repeats() {
        let e = crate::bundled::lace_curtain();
        let s = Schedule::new(&e, &ParticipantId::numbered(1)).expect("schedule");
        assert_eq!(s.len(), 56);
        assert_eq!(adjacent_repeats(s.trials()), 0);
        assert!(s.break_before(14) && !s.break_before(13) && !s.break_before(0));
    }

    #[test]
    fn nakaya_orientation_is_balanced_within_a_participant() {
        for t in 2..12 {
            let pairs = base_oriented_pairs(t, 5);
            let mut firsts = vec![0usize; t];
            for p in &pairs {
                firsts[p.first] += 1;
            }
            let (lo, hi) = ((t - 1) / 2, t / 2);
            assert!(
                firsts.iter().all(|&f| f >= lo && f <= hi),
                "t={t}: {firsts:?}"
            );
        }
    }

    #[test]
    fn methods_that_deal_pairs_need_a_judge_number() {
        let anna = ParticipantId::new("anna").expect("valid id");
        let e = crate::bundled::lace_curtain();
        assert!(Schedule::new(&e, &anna).is_ok(), "Ura needs no number");
        for method in ["nakaya", "original", "haga"] {
            let e = crate::experiment::load_edited(|s| {
                s.replace("method = \"ura\"", &format!("method = \"{method}\""))
            })
            .expect("valid with another method");
            assert!(matches!(
                Schedule::new(&e, &anna),
                Err(ScheduleError::NeedsJudgeNumber { .. })
            ));
            let s = Schedule::new(&e, &ParticipantId::numbered(3)).expect("numbered id");
            assert!(!s.is_empty());
        }
    }

    #[test]
    fn an_assigned_judge_number_deals_as_the_same_trailing_digits_do() {
        let anna = ParticipantId::new("anna").expect("valid id");
        for method in ["nakaya", "original", "haga", "ura"] {
            let e = crate::experiment::load_edited(|s| {
                s.replace("method = \"ura\"", &format!("method = \"{method}\""))
            })
            .expect("valid with another method");
            for judge in 1..=6 {
                let numbered = ParticipantId::numbered(judge);
                let by_digits = Schedule::new(&e, &numbered).expect("numbered id");
                assert_eq!(
                    Schedule::for_judge(&e, &numbered, judge),
                    by_digits,
                    "{method}"
                );
                // Another id under the same number gets the same pairs (its own order).
                let assigned = Schedule::for_judge(&e, &anna, judge);
                let pairs = |s: &Schedule| {
                    let mut v: Vec<(usize, usize)> =
                        s.trials().iter().map(|t| (t.first, t.second)).collect();
                    v.sort_unstable();
                    v
                };
                assert_eq!(
                    pairs(&assigned),
                    pairs(&by_digits),
                    "{method} judge {judge}"
                );
                assert_eq!(assigned.participant(), &anna);
            }
            if method != "ura" {
                // Different numbers deal different pairs or sides in these designs.
                let (a, b) = (
                    Schedule::for_judge(&e, &anna, 1),
                    Schedule::for_judge(&e, &anna, 2),
                );
                assert_ne!(a.trials(), b.trials(), "{method}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn ura_is_complete_and_deterministic(t in 2usize..10, seed in any::<u64>(), judge in 1u64..1000) {
            let a = schedule_pairs(Method::Ura, t, judge, 1, seed);
            prop_assert_eq!(&a, &schedule_pairs(Method::Ura, t, judge, 1, seed));
            let c = counts(a.iter().copied());
            prop_assert_eq!(a.len(), t * (t - 1));
            prop_assert!(c.values().all(|&n| n == 1));
            prop_assert!(c.keys().all(|&(i, j)| i != j && i < t && j < t));
            if t >= 5 {
                prop_assert_eq!(adjacent_repeats(&a), 0);
            }
        }

        #[test]
        fn nakaya_is_complete_and_counterbalanced(t in 2usize..11, n_half in 1u64..6, start in 1u64..500, seed in any::<u64>()) {
            let mut all = Vec::new();
            for judge in start..start + 2 * n_half {
                let s = schedule_pairs(Method::Nakaya, t, judge, 1, seed);
                prop_assert_eq!(&s, &schedule_pairs(Method::Nakaya, t, judge, 1, seed));
                prop_assert_eq!(s.len(), t * (t - 1) / 2);
                let mut unordered: Vec<(usize, usize)> =
                    s.iter().map(|p| (p.first.min(p.second), p.first.max(p.second))).collect();
                unordered.sort_unstable();
                unordered.dedup();
                prop_assert_eq!(unordered.len(), t * (t - 1) / 2, "each unordered pair once");
                if t >= 6 {
                    prop_assert_eq!(adjacent_repeats(&s), 0);
                }
                all.extend(s);
            }
            // Over an even run of judges each order of each pair appears n_half times.
            let c = counts(all);
            prop_assert_eq!(c.len(), t * (t - 1));
            prop_assert!(c.values().all(|&n| n as u64 == n_half));
        }

        #[test]
        fn original_deals_each_ordered_pair_n_times(t in 2usize..9, k in 1usize..8, n in 1usize..4, start in 1u64..300, seed in any::<u64>()) {
            let b = judges_per_replicate(Method::Original, t, k);
            let mut all = Vec::new();
            for judge in start..start + (n * b) as u64 {
                let s = schedule_pairs(Method::Original, t, judge, k, seed);
                prop_assert!(s.len() <= k && !s.is_empty());
                all.extend(s);
            }
            let c = counts(all);
            prop_assert_eq!(c.len(), t * (t - 1));
            prop_assert!(c.values().all(|&m| m == n), "each unordered pair to 2n judges, n per order");
        }

        #[test]
        fn haga_deals_each_unordered_pair_n_times_with_sides_balanced(t in 2usize..9, k in 1usize..6, n_half in 1usize..3, seed in any::<u64>()) {
            let b = judges_per_replicate(Method::Haga, t, k);
            let mut all = Vec::new();
            for judge in 1..=(2 * n_half * b) as u64 {
                all.extend(schedule_pairs(Method::Haga, t, judge, k, seed));
            }
            let c = counts(all);
            // Two consecutive replicates show each pair once in each order.
            prop_assert_eq!(c.len(), t * (t - 1));
            prop_assert!(c.values().all(|&m| m == n_half));
        }

        #[test]
        fn different_participants_get_different_orders(seed in any::<u64>()) {
            let a = schedule_pairs(Method::Ura, 8, 1, 1, seed);
            let b = schedule_pairs(Method::Ura, 8, 2, 1, seed);
            prop_assert_ne!(a, b);
        }
    }
}
