//! Participant consistency flags and bootstrap intervals.

use lacelab_analysis::{
    AnalysisOptions, BootstrapOptions, Method, ReadOptions, Scale, SimulationSpec, analyse,
    bootstrap_scale_values, parse_responses_csv, simulate,
};

#[test]
fn a_reversed_participant_is_flagged_and_a_cycle_counted() {
    // P1, P2 agree A > B > C; P3 answers the reverse; P4 is circular (A > B, B > C, C > A).
    let text = "participant,trial,first,second,word_pair,rating
P1,1,A,B,w,1
P1,2,B,C,w,1
P1,3,A,C,w,2
P2,1,A,B,w,2
P2,2,B,C,w,1
P2,3,C,A,w,-2
P3,1,A,B,w,-1
P3,2,B,C,w,-1
P3,3,A,C,w,-2
P4,1,A,B,w,1
P4,2,B,C,w,1
P4,3,C,A,w,1
";
    let r = parse_responses_csv(text.as_bytes(), "c.csv", &ReadOptions::default()).expect("reads");
    let a = analyse(
        &r,
        &AnalysisOptions {
            method: Some(Method::Nakaya),
            ..Default::default()
        },
    )
    .expect("analyses");
    let p = &a.scales[0].participants;
    assert_eq!(p.len(), 4);
    assert!(!p[0].flagged && !p[1].flagged);
    assert!(p[2].flagged && p[2].correlation_with_group.expect("r") < 0.0);
    assert_eq!((p[3].circular_triads, p[3].max_circular_triads), (1, 1));
    assert!(p[3].flagged);
}

#[test]
fn bootstrap_is_seeded_and_its_se_matches_the_plug_in_one() {
    let spec = SimulationSpec {
        method: Method::Nakaya,
        true_values: vec![-0.6, -0.1, 0.2, 0.5],
        n_replications: 60,
        n_word_pairs: 1,
        noise_sd: 1.0,
        order_effect: 0.0,
        scale: Scale::FIVE_POINT,
        seed: 3,
    };
    let responses = simulate(&spec).expect("sim");
    let options = AnalysisOptions {
        method: Some(Method::Nakaya),
        ..Default::default()
    };
    let boot = BootstrapOptions {
        n_resamples: 300,
        seed: 9,
        level: 0.95,
    };
    let a = bootstrap_scale_values(&responses, &options, &boot).expect("bootstrap");
    let b = bootstrap_scale_values(&responses, &options, &boot).expect("bootstrap");
    assert_eq!(a, b, "same seed, same intervals");
    let full = analyse(&responses, &options).expect("analyses");
    let w = &full.scales[0];
    // α̂_i is the mean over participants of z_l = x_i.l/t (folded), so the bootstrap SE must
    // approach the plug-in √(Σ(z_l − z̄)²/N)/√N as resamples grow (300: ~4 % Monte-Carlo error).
    let (t, n) = (4usize, 60usize);
    let mut z = vec![vec![0.0; n]; t];
    for j in &responses.judgements {
        let r = f64::from(j.rating) / t as f64;
        z[j.first as usize][j.participant as usize] += r;
        z[j.second as usize][j.participant as usize] -= r;
    }
    for interval in &a[0].1 {
        let value = w.scale_values[&interval.stimulus].expect("shown");
        assert!(interval.low.expect("low") <= value && value <= interval.high.expect("high"));
        let i: usize = interval.stimulus[1..].parse().expect("S0i");
        let mean = z[i].iter().sum::<f64>() / n as f64;
        assert!((mean - value).abs() < 1e-12, "α̂ is the mean of z");
        let plug_in = (z[i].iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt()
            / (n as f64).sqrt();
        let ratio = interval.se.expect("se") / plug_in;
        assert!(
            (0.85..1.15).contains(&ratio),
            "{}: ratio {ratio}",
            interval.stimulus
        );
    }
}

#[test]
fn power_grows_with_participants_and_stays_small_without_a_difference() {
    let mut spec = SimulationSpec {
        method: Method::Nakaya,
        true_values: vec![0.0, 0.5, 0.0, 0.0],
        n_replications: 0,
        n_word_pairs: 1,
        noise_sd: 1.0,
        order_effect: 0.0,
        scale: Scale::FIVE_POINT,
        seed: 5,
    };
    let power =
        lacelab_analysis::power_by_simulation(&spec, &[4, 16, 48], 0.05, 100).expect("runs");
    assert!(
        power[0].1 < power[1].1 && power[1].1 < power[2].1,
        "{power:?}"
    );
    assert!(power[2].1 > 0.8, "{power:?}");
    spec.true_values = vec![0.0; 4];
    let null = lacelab_analysis::power_by_simulation(&spec, &[16], 0.05, 200).expect("runs");
    // One of six pairs under a family-wise 5 % test: well under 5 %.
    assert!(null[0].1 < 0.05, "{null:?}");
}
