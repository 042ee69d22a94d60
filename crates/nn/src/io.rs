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
        safetensors::tensor::serialize(views, Some(self.metadata.clone()))
            .map_err(|e| NnError::Format(format!("serialise: {e}")))
    }
    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<(), NnError> {
        write_atomic(path, &self.to_bytes()?)
    }
}

/// Writes `bytes` to `path` via `path.tmp` + rename, so a reader never sees a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), NnError> {
    use std::io::Write;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let io = |e: std::io::Error| NnError::Io(format!("{}: {e}", path.display()));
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
        let bytes = std::fs::read(path).map_err(|e| NnError::Io(format!("{}: {e}", path.display())))?;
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
