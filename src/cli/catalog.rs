//! `lacelab catalog FABRIC.toml... [--model MODEL.json] [--light L]... [--quick] -o DIR`: the
//! curtain catalogue — per fabric its animation under each chosen light (`--light` repeated;
//! baked as `lacelab bake` does, one stimulus folder per light, with `--shard`/`--cache` for many
//! machines), its optics, its KES values (given, and
//! predicted from its optics by the model, marked so, with the residual SD) and its predicted
//! impressions, as static pages sorted by name and by each impression (lacelab-pipeline).
//! `--catalog CSV` adds the rows of a fabric table (such as the bundled `fabric-catalog.csv`:
//! optical summary and KES values per fabric): a row has no BTDF/BRDF, so its curtain moves with
//! the row's bend and shear but is drawn with a stand-in look (`--look`, default the bundled
//! middle fabric), which its card says.

use std::path::PathBuf;

use lacelab_pipeline::catalog::{CatalogOptions, CatalogProgress, build};
use lacelab_stimuli::Shard;

use super::bake::{BakeBar, print_outcome};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Fabric files (`[optics]`, `[kes]`, `[yarn]`, `[lace]`, as in an experiment's fabrics/);
    /// each one's id is its file name without `.toml`.
    pub fabrics: Vec<PathBuf>,
    /// A fabric table (`fabric,<optical features>,…,bend_gf_cm2_per_cm,shear_gf_per_cm_deg`):
    /// one more card per row.
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// The look (and weight) the table's rows are drawn with (default: the bundled middle
    /// fabric).
    #[arg(long)]
    pub look: Option<PathBuf>,
    /// Optic→motion model (`lacelab model export`): predicted KES values and impressions.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Light: window-noon, overcast, evening, or an equirectangular .hdr/.png sky. Repeat it for
    /// several lights (`--light window-noon --light overcast`): every fabric is baked under each,
    /// into stimuli/<light>/, and each card shows them side by side. A comma is part of the name
    /// (paths may hold one). The same light twice is refused. Default: the experiment's light.
    #[arg(long = "light", value_name = "L")]
    pub lights: Vec<String>,
    /// Cloth scene of the curtain (default: the bundled curtain).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Small, fast animations (draft cloth, 1 s, 160×120).
    #[arg(long)]
    pub quick: bool,
    /// Bake only part K of N of the animations, of all fabrics under all lights together (see
    /// `lacelab bake --shard`); the pages are written by a run without --shard.
    #[arg(long, value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Shared cache of finished animations by content key.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// Output folder (pages, stimuli/<light>/, experiment/).
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let options = CatalogOptions {
        fabrics: args.fabrics,
        catalog: args.catalog,
        look: args.look,
        model: args.model,
        lights: args.lights,
        scene: args.scene,
        quick: args.quick,
        shard: args.shard,
        cache: args.cache,
        out: args.out,
    };
    let shard = options.shard;
    let bar = BakeBar::new()?;
    let outcome = build(&options, &mut |p| match p {
        CatalogProgress::Bake(p) => bar.show(p),
        CatalogProgress::Baked {
            light,
            outcome,
            stimuli_dir,
        } => {
            bar.finish();
            println!("light {}:", light.label);
            print_outcome(
                outcome,
                stimuli_dir,
                shard.unwrap_or(Shard::ALL),
                "lacelab catalog",
            );
        }
    });
    bar.finish();
    match outcome?.pages {
        Some(pages) => println!(
            "wrote {} pages; open {}",
            pages.len(),
            options.out.join("index.html").display()
        ),
        None => println!(
            "the pages are written by `lacelab catalog` without --shard once every shard is done"
        ),
    }
    Ok(())
}
