//! `lacelab bsdf-info FILE [--json]`: summary of an LBNL Klems BSDF XML file (plain or gzipped):
//! basis, patches, and per matrix its normal-hemispherical value Σ_o Λ_o M[o][0].

use std::path::PathBuf;

use lacelab_btdf::read_klems_xml;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Klems BSDF XML file (.xml or .xml.gz).
    pub file: PathBuf,
    /// Print the JSON summary (layout in docs/formats.md) instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let bsdf = read_klems_xml(&args.file)?;
    let summary = bsdf.summary();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!("{}", args.file.display());
    println!(
        "basis: {} ({} patches, {} rings)",
        summary.basis,
        summary.n_patches,
        bsdf.basis.rings.len()
    );
    println!(
        "{:<12} {:<20} {:>22}",
        "wavelength", "direction", "normal hemispherical"
    );
    for m in &summary.matrices {
        println!(
            "{:<12} {:<20} {:>22.6}",
            m.wavelength,
            m.direction.as_str(),
            m.normal_hemispherical
        );
    }
    Ok(())
}
