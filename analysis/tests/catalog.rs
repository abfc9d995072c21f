//! The shipped synthetic fabric catalogue is exactly what its documented generator writes, and
//! the motion model fitted on it follows the relations it was generated from.

use lacelab_analysis::{
    ModelSpec, fit_motion_model, parse_feature_table, synthetic_fabric_catalog_csv,
};

const SHIPPED: &str = include_str!("../../experiments/lace-curtain/fabric-catalog.csv");

#[test]
fn shipped_catalog_is_regenerated_byte_for_byte() {
    assert_eq!(SHIPPED, synthetic_fabric_catalog_csv(12, 20_261_213));
}

#[test]
fn fitted_model_follows_the_generating_relations() {
    let table = parse_feature_table(SHIPPED.as_bytes(), "fabric-catalog.csv").expect("valid");
    // Bend rises with warp thickness; specular reflectance falls with weft thickness.
    let warp = table.column("warp_thickness_mm").expect("column");
    let weft = table.column("weft_thickness_mm").expect("column");
    let bend = table.column("bend_gf_cm2_per_cm").expect("column");
    let spec = table.column("specular_reflectance").expect("column");
    let corr = |a: &[f64], b: &[f64]| {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    };
    assert!(corr(warp, bend) > 0.9 && corr(weft, spec) < -0.9);
    let spec_only = ModelSpec {
        inputs: vec!["specular_reflectance".into()],
        ..ModelSpec::default()
    };
    let (model, _) = fit_motion_model(&table, &spec_only).expect("fits");
    // Less specular reflection ⇒ thicker weft ⇒ thicker warp ⇒ stiffer.
    assert!(model.outputs[0].coefficients["specular_reflectance"] < 0.0);
    assert!(model.outputs[0].r_squared.expect("defined") > 0.7);
}
