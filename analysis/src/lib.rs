//! Analysis of paired-comparison ratings for lacelab.
