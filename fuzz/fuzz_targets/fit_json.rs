//! A fit JSON (the woven model): deserialised as `WovenModel`; a model that validates is
//! baked into a 4×4 LUT (`bake` answers a non-finite value with an error).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(value) = serde_json::from_slice::<serde_json::Value>(data) else {
        return;
    };
    let target = value.get("model").or(value.get("btdf")).unwrap_or(&value);
    if let Ok(model) = serde_json::from_value::<lacelab_btdf::WovenModel>(target.clone())
        && model.validate().is_ok()
    {
        let _ = lacelab_btdf::BtdfLut::bake(&model, 4);
    }
});
