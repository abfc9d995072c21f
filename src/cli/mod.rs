//! One module per subcommand. Each defines `Args` (clap) and `run(Args) -> anyhow::Result<()>`.

pub mod analyze;
pub mod bake;
pub mod bsdf_info;
pub mod catalog;
pub mod demo;
pub mod export;
pub mod fit;
pub mod lut;
pub mod measure;
pub mod model;
pub mod observers;
pub mod plan;
pub mod render;
pub mod serve;
pub mod session;
pub mod simulate;
pub mod tradeoff;
