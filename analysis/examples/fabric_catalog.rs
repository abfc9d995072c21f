//! Regenerates experiments/lace-curtain/fabric-catalog.csv (synthetic, see its .md):
//! `cargo run -p lacelab-analysis --example fabric_catalog > experiments/lace-curtain/fabric-catalog.csv`
#![allow(clippy::print_stdout)]

fn main() {
    print!(
        "{}",
        lacelab_analysis::synthetic_fabric_catalog_csv(12, 20_261_213)
    );
}
