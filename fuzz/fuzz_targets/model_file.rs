//! Model file container (`model::file`): magic, version, CRC-32, JSON header,
//! array table; and the PCA read from it.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.sbmodel");
    if let Ok(file) = scanbooth::model::file::ModelFile::parse(data.to_vec(), path) {
        let _ = scanbooth::model::pca::Pca::read_from(&file);
    }
});
