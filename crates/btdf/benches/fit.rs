//! Placeholder until its issue fills it in.
fn main() {}
