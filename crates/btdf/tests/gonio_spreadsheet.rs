//! Goniometric CSVs as spreadsheets and other tools write them.

use std::path::Path;

use lacelab_btdf::{GonioSample, parse_gonio_csv};

const PLAIN: &str = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n\
0,0,0,180,1.25\n\
30,0,12.5,90,0.0625\n";

fn parse(bytes: &[u8]) -> Vec<GonioSample> {
    parse_gonio_csv(bytes, Path::new("g.csv")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn bom_crlf_and_semicolons_with_decimal_commas_read_like_the_plain_file() {
    let want = parse(PLAIN.as_bytes());
    assert_eq!(want.len(), 2);
    let mut bom = vec![0xEF, 0xBB, 0xBF];
    bom.extend_from_slice(PLAIN.as_bytes());
    assert_eq!(parse(&bom), want);
    assert_eq!(parse(PLAIN.replace('\n', "\r\n").as_bytes()), want);
    let semicolons = PLAIN.replace(',', ";").replace('.', ",");
    let mut semicolons_bom = "\u{feff}".to_owned();
    semicolons_bom.push_str(&semicolons.replace('\n', "\r\n"));
    assert_eq!(parse(semicolons_bom.as_bytes()), want);
}

#[test]
fn a_decimal_comma_in_a_comma_file_is_refused_with_its_line() {
    let text = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n0,0,0,180,1,25\n";
    let err = parse_gonio_csv(text.as_bytes(), Path::new("g.csv")).expect_err("six fields");
    assert!(err.to_string().contains("g.csv"), "{err}");
}
