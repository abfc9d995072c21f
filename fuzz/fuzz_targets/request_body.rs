//! A request body of the online server: `parse_trial` (then the rating checks a trial that
//! parses goes through) and `parse_start`.
#![no_main]

use std::sync::OnceLock;

use lacelab_server::body::{MAX_BODY, parse_start, parse_trial};
use lacelab_session::stored::ordered_ratings;
use lacelab_session::{Experiment, bundled};
use libfuzzer_sys::fuzz_target;

fn experiment() -> &'static Experiment {
    static E: OnceLock<Experiment> = OnceLock::new();
    E.get_or_init(bundled::lace_curtain)
}

fuzz_target!(|data: &[u8]| {
    if let Ok(body) = parse_trial(data) {
        assert!(data.len() <= MAX_BODY);
        if let Some(p) = &body.presentation {
            assert!(p.refresh_hz.is_finite() && p.refresh_hz >= 0.0);
            assert!(p.user_agent.len() <= 512);
        }
        let e = experiment();
        if let Ok(ratings) = ordered_ratings(e, body.ratings.iter().map(|(k, &v)| (k.as_str(), v)))
        {
            assert_eq!(ratings.len(), e.word_pairs().len());
            assert!(ratings.iter().all(|&r| e.scale().contains(r)));
        }
    }
    let _ = parse_start(data);
});
