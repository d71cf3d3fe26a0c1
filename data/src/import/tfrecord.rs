//! TFRecord framing, read record by record from any [`Read`]er (a file is never loaded whole):
//!
//! ```text
//! u64 length (little-endian) | u32 masked crc32c(length) | data[length] | u32 masked crc32c(data)
//! ```
//!
//! with `masked(crc) = ((crc >> 15) | (crc << 17)) + 0xa282ead8`. Both CRCs are checked. A record
//! whose data CRC is wrong is reported and the reader moves on to the next record (its length was
//! sound); a wrong length CRC or a truncated record ends the file, since nothing after it can be
//! trusted.

use std::io::{self, Read};

/// Largest record accepted (1 GiB); a length above it is reported, not allocated.
pub const MAX_RECORD_BYTES: u64 = 1 << 30;

const MASK_DELTA: u32 = 0xa282_ead8;

/// The masked CRC32C of TFRecord framing.
pub fn masked_crc32c(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(MASK_DELTA)
}

/// Frames `data` as one TFRecord record (for writing test files).
pub fn frame(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    out
}

/// A problem with one record.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot read: {0}")]
    Io(#[from] io::Error),
    #[error("truncated record: {0}")]
    Truncated(&'static str),
    #[error("length CRC mismatch (stored {stored:#010x}, computed {computed:#010x}): the length cannot be trusted")]
    LengthCrc { stored: u32, computed: u32 },
    #[error("record of {0} bytes exceeds the limit of {MAX_RECORD_BYTES} bytes")]
    TooLong(u64),
    #[error("data CRC mismatch (stored {stored:#010x}, computed {computed:#010x}): the record is corrupt")]
    DataCrc { stored: u32, computed: u32 },
}

impl RecordError {
    /// Whether the reader can go on with the next record after this error.
    pub fn is_recoverable(&self) -> bool {
        matches!(self, RecordError::DataCrc { .. })
    }
}

/// Reads records one at a time.
pub struct Reader<R> {
    inner: R,
    offset: u64,
    done: bool,
}

impl<R> Reader<R> {
    /// The underlying reader.
    pub fn get_ref(&self) -> &R {
        &self.inner
    }
}

impl<R: Read> Reader<R> {
    pub fn new(inner: R) -> Self {
        Reader { inner, offset: 0, done: false }
    }

    /// The next record as `(byte offset of its header, data)`, `None` at the end of the input.
    /// After an error that is not [recoverable](RecordError::is_recoverable), returns `None`.
    pub fn next_record(&mut self) -> Option<(u64, Result<Vec<u8>, RecordError>)> {
        if self.done {
            return None;
        }
        let start = self.offset;
        match self.read_record() {
            Ok(None) => {
                self.done = true;
                None
            }
            Ok(Some(data)) => Some((start, Ok(data))),
            Err(e) => {
                self.done = !e.is_recoverable();
                Some((start, Err(e)))
            }
        }
    }

    fn read_record(&mut self) -> Result<Option<Vec<u8>>, RecordError> {
        let mut header = [0u8; 12];
        let got = read_full(&mut self.inner, &mut header)?;
        self.offset += got as u64;
        if got == 0 {
            return Ok(None);
        }
        if got < header.len() {
            return Err(RecordError::Truncated("the 12-byte header is cut short"));
        }
        let len_bytes: [u8; 8] = header[..8].try_into().expect("8 bytes");
        let stored = u32::from_le_bytes(header[8..].try_into().expect("4 bytes"));
        let computed = masked_crc32c(&len_bytes);
        if stored != computed {
            return Err(RecordError::LengthCrc { stored, computed });
        }
        let len = u64::from_le_bytes(len_bytes);
        if len > MAX_RECORD_BYTES {
            return Err(RecordError::TooLong(len));
        }
        // `take` + `read_to_end` grows the buffer as bytes arrive: a length that overstates the
        // file allocates no more than the file holds.
        let mut data = Vec::new();
        let got = (&mut self.inner).take(len).read_to_end(&mut data)?;
        self.offset += got as u64;
        if (got as u64) < len {
            return Err(RecordError::Truncated("the data is cut short"));
        }
        let mut footer = [0u8; 4];
        let got = read_full(&mut self.inner, &mut footer)?;
        self.offset += got as u64;
        if got < footer.len() {
            return Err(RecordError::Truncated("the data CRC is cut short"));
        }
        let stored = u32::from_le_bytes(footer);
        let computed = masked_crc32c(&data);
        if stored != computed {
            return Err(RecordError::DataCrc { stored, computed });
        }
        Ok(Some(data))
    }
}

/// Reads until `buf` is full or the input ends; returns how many bytes were read.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn records(bytes: &[u8]) -> Vec<(u64, Result<Vec<u8>, String>)> {
        let mut r = Reader::new(bytes);
        std::iter::from_fn(|| r.next_record()).map(|(o, d)| (o, d.map_err(|e| e.to_string()))).collect()
    }

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // CRC-32C of "123456789" is 0xe3069283 (RFC 3720).
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        // Masked: ((0xe3069283 >> 15) | (0xe3069283 << 17)) + 0xa282ead8, worked out by hand.
        assert_eq!(masked_crc32c(b"123456789"), 0xc78a_b0e5);
    }

    #[test]
    fn frames_read_back_with_offsets() {
        let mut file = frame(b"first");
        file.extend(frame(b""));
        file.extend(frame(b"third record"));
        let got = records(&file);
        assert_eq!(got.len(), 3);
        assert_eq!(got[0], (0, Ok(b"first".to_vec())));
        assert_eq!(got[1], (21, Ok(Vec::new())));
        assert_eq!(got[2], (37, Ok(b"third record".to_vec())));
    }

    #[test]
    fn a_corrupt_data_byte_skips_one_record_only() {
        let mut file = frame(b"first");
        let second = file.len() as u64;
        file.extend(frame(b"second"));
        file.extend(frame(b"third"));
        file[second as usize + 12] ^= 0x01;
        let got = records(&file);
        assert_eq!(got.len(), 3);
        assert_eq!(got[1].0, second);
        assert!(got[1].1.as_ref().unwrap_err().contains("data CRC mismatch"), "{:?}", got[1]);
        assert_eq!(got[2].1, Ok(b"third".to_vec()));
    }

    #[test]
    fn a_corrupt_length_or_truncation_ends_the_file() {
        let mut file = frame(b"first");
        file.extend(frame(b"second"));
        let mut bad = file.clone();
        bad[21] ^= 0x80; // the second record's length
        let got = records(&bad);
        assert_eq!(got.len(), 2);
        assert!(got[1].1.as_ref().unwrap_err().contains("length CRC mismatch"));
        for cut in 1..file.len() {
            let got = records(&file[..cut]);
            let last = got.last().expect("a record or an error");
            if cut != 21 {
                assert!(last.1.as_ref().unwrap_err().contains("truncated"), "cut at {cut}: {last:?}");
            }
        }
    }
}
