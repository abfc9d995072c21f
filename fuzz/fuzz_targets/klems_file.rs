//! A Klems BSDF file, plain or gzipped: `read_klems_xml`. Every input is also tried gzipped,
//! so the gzip path sees the XML mutations too.
#![no_main]
#[path = "common.rs"]
mod common;

use std::io::Write;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("k.xml", data);
    let _ = lacelab_btdf::read_klems_xml(&path);
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(data).expect("gzip");
    let path = common::scratch("k.xml.gz", &gz.finish().expect("gzip"));
    let _ = lacelab_btdf::read_klems_xml(&path);
});
