//! An RLDS dataset's JSON: dataset_info.json and features.json (TFDS's FeaturesDict).
#![no_main]
use libfuzzer_sys::fuzz_target;
use scizor_rlds::dataset_info::DatasetInfoFile;
use scizor_rlds::features::FeatureTree;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(info) = DatasetInfoFile::parse(text) {
            let _ = info.to_json_text();
        }
        let _ = FeatureTree::parse(text);
    }
});
