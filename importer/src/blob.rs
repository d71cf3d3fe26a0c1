//! [`BlobReader`]: `std::io::Read` over a `Blob` (a dropped `File`) inside a worker, one slice
//! at a time through `FileReaderSync` (synchronous, which only workers have).

use js_sys::Reflect;
use std::io;
use wasm_bindgen::{JsCast, JsValue};

/// Reads `blob` from `start` on; every `read` reads one slice of at most the buffer's length.
pub struct BlobReader {
    blob: web_sys::Blob,
    reader: JsValue,
    read_as_array_buffer: js_sys::Function,
    pos: f64,
    size: f64,
}

impl BlobReader {
    /// A reader of `blob` from byte `start`; an error where this scope has no `FileReaderSync`.
    pub fn new(blob: web_sys::Blob, start: u64) -> Result<BlobReader, String> {
        let constructor = Reflect::get(&js_sys::global(), &"FileReaderSync".into())
            .ok()
            .and_then(|c| c.dyn_into::<js_sys::Function>().ok())
            .ok_or("no FileReaderSync here (it exists only in workers)")?;
        let reader = Reflect::construct(&constructor, &js_sys::Array::new())
            .map_err(|e| format!("new FileReaderSync() failed: {e:?}"))?;
        let read_as_array_buffer = Reflect::get(&reader, &"readAsArrayBuffer".into())
            .ok()
            .and_then(|f| f.dyn_into::<js_sys::Function>().ok())
            .ok_or("FileReaderSync has no readAsArrayBuffer")?;
        let size = blob.size();
        Ok(BlobReader { blob, reader, read_as_array_buffer, pos: start as f64, size })
    }

    /// Bytes read so far, counted from the start of the blob.
    pub fn position(&self) -> u64 {
        self.pos as u64
    }
}

impl io::Read for BlobReader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let end = (self.pos + buf.len() as f64).min(self.size);
        if end <= self.pos {
            return Ok(0);
        }
        let slice = self
            .blob
            .slice_with_f64_and_f64(self.pos, end)
            .map_err(|e| io::Error::other(format!("Blob.slice failed: {e:?}")))?;
        let buffer = self
            .read_as_array_buffer
            .call1(&self.reader, &slice)
            .map_err(|e| io::Error::other(format!("the browser could not read the file: {e:?}")))?;
        let bytes = js_sys::Uint8Array::new(&buffer);
        let n = bytes.length() as usize;
        bytes.copy_to(&mut buf[..n]);
        self.pos += n as f64;
        Ok(n)
    }
}
