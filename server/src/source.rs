//! What the stores share: where an entry was read from, what was rejected and why, and the
//! content hash that names a served body.

pub use scene::listing::{Origin, Rejected};
use sha2::{Digest, Sha256};

/// Lower-case hex SHA-256 of `bytes`: the content hash served as the strong `ETag` and the
/// `?v=` version of a body.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut hex = String::with_capacity(64);
    for b in digest {
        hex.push(char::from_digit(u32::from(b >> 4), 16).unwrap_or('0'));
        hex.push(char::from_digit(u32::from(b & 15), 16).unwrap_or('0'));
    }
    hex
}

#[cfg(test)]
mod tests {
    #[test]
    fn sha256_of_the_empty_string_is_the_known_one() {
        assert_eq!(super::sha256_hex(b""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
        assert_eq!(super::sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }
}
