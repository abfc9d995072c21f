//! Curtain motion for lacelab: XPBD small-step cloth simulation in f64, driven by KES bend and
//! shear values.
//!
//! [`KesValues`] is the fabric's measured mechanics in KES units (as on the instrument's
//! print-out); it converts once, here, to SI.

mod kes;

pub use kes::KesValues;
