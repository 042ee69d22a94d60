//! Safetensors files: a small builder/reader over the `safetensors` crate for f32/f64/u8/u64
//! tensors plus string metadata, and atomic file writes (temporary file + rename).

use crate::NnError;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::Path;

/// Tensors to be written into one safetensors file.
#[derive(Debug, Default)]
pub struct TensorWriter {
    entries: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    /// Free-form string metadata stored in the file header.
    pub metadata: HashMap<String, String>,
}

impl TensorWriter {
    /// An empty file: no tensors, no metadata.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds the f32 tensor `name` with `shape` (row-major `data`).
    pub fn f32(&mut self, name: &str, shape: &[usize], data: &[f32]) {
        self.entries.push((
            name.into(),
            Dtype::F32,
            shape.to_vec(),
            data.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ));
    }
    /// Adds the 1-D f64 tensor `name`.
    pub fn f64(&mut self, name: &str, data: &[f64]) {
        self.entries.push((
            name.into(),
            Dtype::F64,
            vec![data.len()],
            data.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ));
    }
    /// Adds the 1-D u64 tensor `name`.
    pub fn u64(&mut self, name: &str, data: &[u64]) {
        self.entries.push((
            name.into(),
            Dtype::U64,
            vec![data.len()],
            data.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ));
    }
    /// Adds the 1-D u8 tensor `name` (raw bytes).
    pub fn u8(&mut self, name: &str, data: &[u8]) {
        self.entries.push((name.into(), Dtype::U8, vec![data.len()], data.to_vec()));
    }
    /// The serialised file.
    pub fn to_bytes(&self) -> Result<Vec<u8>, NnError> {
        let views = self
            .entries
            .iter()
            .map(|(n, d, s, b)| TensorView::new(*d, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| NnError::Format(format!("tensor view: {e}")))?;
        let bytes = safetensors::tensor::serialize(views, Some(self.metadata.clone()))
            .map_err(|e| NnError::Format(format!("serialise: {e}")))?;
        canonical_header(bytes)
    }
    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<(), NnError> {
        write_atomic(path, &self.to_bytes()?)
    }
}

/// The same file with its JSON header's keys in sorted order. `safetensors` writes the
/// `__metadata__` entries in a `HashMap`'s order, which changes from process to process, so a file
/// with more than one entry would not be the same bytes for the same content; sorted, it is.
/// The tensor data and their offsets are unchanged; the header is padded with spaces to a
/// multiple of 8 bytes, as `safetensors` does.
fn canonical_header(bytes: Vec<u8>) -> Result<Vec<u8>, NnError> {
    let bad = |e: String| NnError::Format(format!("serialised header: {e}"));
    let n = u64::from_le_bytes(bytes.get(..8).ok_or_else(|| bad("too short".into()))?.try_into().expect("8 bytes"));
    let n = usize::try_from(n).map_err(|e| bad(e.to_string()))?;
    let header = bytes.get(8..8 + n).ok_or_else(|| bad("shorter than its length".into()))?;
    // serde_json's map is ordered by key (the workspace does not enable `preserve_order`).
    let value: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(header).map_err(|e| bad(e.to_string()))?;
    let mut text = serde_json::to_vec(&value).map_err(|e| bad(e.to_string()))?;
    while text.len() % 8 != 0 {
        text.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + text.len() + bytes.len() - 8 - n);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    Ok(out)
}

/// Writes `bytes` to `path` via `path.tmp` + rename, so a reader never sees a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NnError> {
    use std::io::Write;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let io = |source: std::io::Error| NnError::Io { path: path.to_path_buf(), source };
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
}

/// A safetensors file read into memory.
#[derive(Debug)]
pub struct TensorReader {
    bytes: Vec<u8>,
    name: String,
}

impl TensorReader {
    /// Reads and validates the safetensors file at `path`.
    pub fn open(path: &Path) -> Result<Self, NnError> {
        let bytes = std::fs::read(path).map_err(|source| NnError::Io { path: path.to_path_buf(), source })?;
        let r = Self { bytes, name: path.display().to_string() };
        r.st()?; // validate once
        Ok(r)
    }
    fn st(&self) -> Result<SafeTensors<'_>, NnError> {
        SafeTensors::deserialize(&self.bytes).map_err(|e| NnError::Format(format!("{}: {e}", self.name)))
    }
    /// The metadata entry `key`.
    pub fn meta(&self, key: &str) -> Result<String, NnError> {
        let (_, m) =
            SafeTensors::read_metadata(&self.bytes).map_err(|e| NnError::Format(format!("{}: {e}", self.name)))?;
        m.metadata()
            .as_ref()
            .and_then(|h| h.get(key).cloned())
            .ok_or_else(|| NnError::Format(format!("{}: metadata `{key}` missing", self.name)))
    }
    fn raw(&self, name: &str, dtype: Dtype) -> Result<(Vec<usize>, Vec<u8>), NnError> {
        let st = self.st()?;
        let t = st.tensor(name).map_err(|e| NnError::Format(format!("{}: tensor `{name}`: {e}", self.name)))?;
        if t.dtype() != dtype {
            return Err(NnError::Format(format!(
                "{}: tensor `{name}` has dtype {:?}, expected {dtype:?}",
                self.name,
                t.dtype()
            )));
        }
        Ok((t.shape().to_vec(), t.data().to_vec()))
    }
    /// An f32 tensor with its shape.
    pub fn f32(&self, name: &str) -> Result<(Vec<usize>, Vec<f32>), NnError> {
        let (s, b) = self.raw(name, Dtype::F32)?;
        Ok((s, b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect()))
    }
    /// The values of the f64 tensor `name`, flattened.
    pub fn f64(&self, name: &str) -> Result<Vec<f64>, NnError> {
        let (_, b) = self.raw(name, Dtype::F64)?;
        Ok(b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }
    /// Whether the file holds a tensor `name`.
    pub fn has(&self, name: &str) -> bool {
        self.st().map(|st| st.tensor(name).is_ok()).unwrap_or(false)
    }
    /// The values of the u64 tensor `name`, flattened.
    pub fn u64(&self, name: &str) -> Result<Vec<u64>, NnError> {
        let (_, b) = self.raw(name, Dtype::U64)?;
        Ok(b.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
    }
    /// The bytes of the u8 tensor `name`.
    pub fn u8(&self, name: &str) -> Result<Vec<u8>, NnError> {
        Ok(self.raw(name, Dtype::U8)?.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_content_gives_the_same_bytes_and_reads_back() {
        let write = |order: &[usize]| {
            let mut w = TensorWriter::new();
            w.f32("x", &[2], &[1.0, 2.0]);
            w.u64("n", &[7]);
            for &i in order {
                w.metadata.insert(format!("key_{i}"), format!("value {i}"));
            }
            w.to_bytes().unwrap()
        };
        let a = write(&(0..20).collect::<Vec<_>>());
        let b = write(&(0..20).rev().collect::<Vec<_>>());
        assert_eq!(a, b);
        let n = u64::from_le_bytes(a[..8].try_into().unwrap()) as usize;
        assert_eq!(n % 8, 0);
        let header = std::str::from_utf8(&a[8..8 + n]).unwrap();
        assert!(header.find("key_0").unwrap() < header.find("key_1\"").unwrap(), "{header}");
        let dir = std::env::temp_dir().join(format!("nn_io_canonical_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("t.safetensors");
        write_atomic(&f, &a).unwrap();
        let r = TensorReader::open(&f).unwrap();
        assert_eq!(r.f32("x").unwrap(), (vec![2], vec![1.0, 2.0]));
        assert_eq!(r.meta("key_13").unwrap(), "value 13");
        std::fs::remove_dir_all(&dir).ok();
    }
}
