//! Model file container (`model::file`): magic, version, CRC-32, JSON header,
//! array table; and the PCA read from it. Random bytes almost never carry a
//! valid CRC-32, so each input is also parsed with its checksum fixed up
//! (the input minus its last 4 bytes, plus their CRC-32): that lets the
//! fuzzer reach the header and array-table checks behind the checksum.
#![no_main]
use libfuzzer_sys::fuzz_target;

fn parse(bytes: Vec<u8>) {
    let path = std::path::Path::new("fuzz.sbmodel");
    if let Ok(file) = scanbooth::model::file::ModelFile::parse(bytes, path) {
        let _ = scanbooth::model::pca::Pca::read_from(&file);
    }
}

fuzz_target!(|data: &[u8]| {
    parse(data.to_vec());
    if data.len() >= 4 {
        let mut fixed = data[..data.len() - 4].to_vec();
        let crc = crc32fast::hash(&fixed);
        fixed.extend_from_slice(&crc.to_le_bytes());
        parse(fixed);
    }
});
