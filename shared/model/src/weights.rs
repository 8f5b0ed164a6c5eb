//! Model weights (and the learner's optimiser state) as safetensors bytes: tensor names sorted,
//! f32 little-endian, and a metadata header naming the format, variant, profile and architecture,
//! so a loader can refuse weights of another shape or variant with an error that says what differs
//! — and a trained encoder opens in PyTorch as it is (`safetensors.torch.load`).

use std::collections::{BTreeMap, HashMap};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use tch::{Device, Kind, Tensor};

/// The `format` entry of every file we write; bump it when the layout changes.
pub const FORMAT: &str = "playroom-weights-1";

/// A safetensors file opens with its header's length as a little-endian u64.
const SAFETENSORS_LEN_BYTES: usize = 8;

/// Every f32 finite with |x| ≤ `bound`: on the bits, |x| is the word without its sign, and for
/// non-negative floats (inf and NaN included, above every finite bound) the order of the bits is
/// the order of the values. A fold without early exit, as `all_finite_f32`.
fn all_within_f32(bytes: &[u8], bound: f32) -> bool {
    let limit = bound.abs().to_bits();
    !bytes.chunks_exact(4).fold(false, |bad, b| bad | (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) & 0x7fff_ffff > limit))
}

/// Whether every little-endian f32 in `bytes` is finite (exponent not all ones, which is NaN or
/// ±inf). A fold without early exit, so the compiler vectorises it: 2.3-2.8x faster than `all` on an
/// actor's 0.84 MB of weights, which it checks at every broadcast.
fn all_finite_f32(bytes: &[u8]) -> bool {
    const EXPONENT: u32 = 0x7f80_0000;
    !bytes.chunks_exact(4).fold(false, |bad, b| bad | (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) & EXPONENT == EXPONENT))
}

#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("not a safetensors weights file: {0}")]
    Format(String),
    #[error("weights header lacks the `{0}` entry")]
    MissingMetadata(&'static str),
    #[error("weights are format `{found}`, expected `{expected}`")]
    FormatVersion { expected: String, found: String },
    #[error("weights are for variant {found}, but this model is {expected}")]
    Variant { expected: String, found: String },
    #[error("weights architecture differs from this model's: {0}")]
    Architecture(String),
    #[error("weights lack tensor `{0}`")]
    MissingTensor(String),
    #[error("weights hold tensor `{0}`, which this model does not have")]
    UnexpectedTensor(String),
    #[error("tensor `{name}` has shape {found:?}, but this model expects {expected:?}")]
    Shape { name: String, expected: Vec<i64>, found: Vec<i64> },
    #[error("tensor `{name}` is {found}, expected F32")]
    Dtype { name: String, found: String },
    #[error("tensor `{name}` holds a NaN or infinite value")]
    NonFinite { name: String },
    #[error("tensor `{name}` holds a value beyond ±{bound}, which training does not produce (transport.max_weight)")]
    OutOfRange { name: String, bound: f32 },
}

/// A decoded file: its metadata and its tensors (on the CPU), by name.
#[derive(Debug)]
pub struct WeightsFile {
    pub metadata: HashMap<String, String>,
    pub tensors: BTreeMap<String, Tensor>,
}

impl WeightsFile {
    /// A metadata entry, or the error naming it.
    pub fn meta(&self, key: &'static str) -> Result<&str, WeightsError> {
        self.metadata.get(key).map(String::as_str).ok_or(WeightsError::MissingMetadata(key))
    }
}

/// Serialise named f32 tensors (any device) with a metadata header. The names must be unique.
pub fn to_bytes(tensors: &[(String, Tensor)], metadata: HashMap<String, String>) -> Vec<u8> {
    let raw: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(name, t)| {
            let t = t.detach().to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
            let numel = t.numel();
            let mut bytes = vec![0u8; 4 * numel];
            t.copy_data_u8(&mut bytes, numel);
            let shape = t.size().iter().map(|&d| d as usize).collect();
            (name.clone(), shape, bytes)
        })
        .collect();
    let views = raw.iter().map(|(name, shape, bytes)| {
        let view = TensorView::new(Dtype::F32, shape.clone(), bytes).expect("shape matches the bytes");
        (name.as_str(), view)
    });
    // safetensors sorts by dtype, then name; all ours are F32, so the file is sorted by name.
    safetensors::serialize(views, Some(metadata)).expect("f32 tensors always serialise")
}

/// Parse a file written by `to_bytes` (or by `safetensors.torch.save`, with metadata).
pub fn from_bytes(bytes: &[u8]) -> Result<WeightsFile, WeightsError> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| WeightsError::Format(e.to_string()))?;
    let metadata = header.metadata().clone().unwrap_or_default();
    let file = SafeTensors::deserialize(bytes).map_err(|e| WeightsError::Format(e.to_string()))?;
    let mut tensors = BTreeMap::new();
    for (name, view) in file.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(WeightsError::Dtype { name, found: format!("{:?}", view.dtype()) });
        }
        let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
        tensors.insert(name, Tensor::from_data_size(view.data(), &shape, Kind::Float));
    }
    Ok(WeightsFile { metadata, tensors })
}

/// Copy `file`'s tensors whose names start with `prefix` (prefix stripped) into `targets`, which
/// must match them one to one in name and shape and hold only finite values. Checks everything
/// before changing anything, so a refused file leaves every target as it was: an actor keeps acting
/// with the weights it has, and one NaN would otherwise reach every later action and update.
pub fn copy_into(targets: &[(String, Tensor)], file: &WeightsFile, prefix: &str) -> Result<(), WeightsError> {
    let source: BTreeMap<&str, &Tensor> = file.tensors.iter().filter_map(|(name, t)| name.strip_prefix(prefix).map(|n| (n, t))).collect();
    for (name, target) in targets {
        let found = source.get(name.as_str()).ok_or_else(|| WeightsError::MissingTensor(format!("{prefix}{name}")))?;
        if found.size() != target.size() {
            return Err(WeightsError::Shape { name: format!("{prefix}{name}"), expected: target.size(), found: found.size() });
        }
        // A scalar reduction: a NaN blob of the right shapes parses and would otherwise load.
        if !bool::try_from(found.isfinite().all()).unwrap_or(false) {
            return Err(WeightsError::NonFinite { name: format!("{prefix}{name}") });
        }
    }
    let known: std::collections::HashSet<&str> = targets.iter().map(|(n, _)| n.as_str()).collect();
    if let Some(extra) = source.keys().find(|n| !known.contains(*n)) {
        return Err(WeightsError::UnexpectedTensor(format!("{prefix}{extra}")));
    }
    tch::no_grad(|| {
        for (name, target) in targets {
            target.shallow_clone().copy_(source[name.as_str()]);
        }
    });
    Ok(())
}

/// Load a serialised file straight from `bytes` into `targets` (an actor takes every broadcast this
/// way): the same checks and the same all-or-nothing rule as [`from_bytes`] + [`copy_into`], but
/// without building a tensor per entry first. Entries whose names start with `ignore_prefix` (the
/// optimiser's, in a trainer state) are skipped. `check_metadata` sees the header before anything
/// is copied. At one load per update in each of 16 actors the tensor-by-tensor path cost 0.43 ms
/// of every actor step in the running system (notes/performance.md). The raw copy bypasses
/// autograd's version counter: only for parameters not in a live graph (acting copies, loading).
pub fn load_into(
    targets: &[(String, Tensor)],
    bytes: &[u8],
    ignore_prefix: &str,
    max_abs: f32,
    check_metadata: impl FnOnce(&HashMap<String, String>) -> Result<(), WeightsError>,
) -> Result<(), WeightsError> {
    // One parse of the header (SafeTensors::deserialize would parse it again): read_metadata has
    // checked that the offsets tile the data exactly, so every slice below is in bounds.
    let (n, header) = SafeTensors::read_metadata(bytes).map_err(|e| WeightsError::Format(e.to_string()))?;
    check_metadata(header.metadata().as_ref().unwrap_or(&HashMap::new()))?;
    let data = &bytes[SAFETENSORS_LEN_BYTES + n..];
    let mut source = Vec::with_capacity(targets.len());
    for (name, target) in targets {
        let info = header.info(name).filter(|_| ignore_prefix.is_empty() || !name.starts_with(ignore_prefix));
        let info = info.ok_or_else(|| WeightsError::MissingTensor(name.clone()))?;
        if info.dtype != Dtype::F32 {
            return Err(WeightsError::Dtype { name: name.clone(), found: format!("{:?}", info.dtype) });
        }
        let shape: Vec<i64> = info.shape.iter().map(|&d| d as i64).collect();
        if shape != target.size() {
            return Err(WeightsError::Shape { name: name.clone(), expected: target.size(), found: shape });
        }
        let values = &data[info.data_offsets.0..info.data_offsets.1];
        if !all_finite_f32(values) {
            return Err(WeightsError::NonFinite { name: name.clone() });
        }
        if !all_within_f32(values, max_abs) {
            return Err(WeightsError::OutOfRange { name: name.clone(), bound: max_abs });
        }
        source.push(values);
    }
    let entries = header.offset_keys();
    let kept = entries.iter().filter(|n| ignore_prefix.is_empty() || !n.starts_with(ignore_prefix)).count();
    if kept != targets.len() {
        // Every target was found and names are unique, so some entry is not a target.
        let known: std::collections::HashSet<&str> = targets.iter().map(|(n, _)| n.as_str()).collect();
        let extra = entries.iter().find(|n| (ignore_prefix.is_empty() || !n.starts_with(ignore_prefix)) && !known.contains(n.as_str()));
        return Err(WeightsError::UnexpectedTensor(extra.cloned().unwrap_or_default()));
    }
    tch::no_grad(|| {
        for ((_, target), data) in targets.iter().zip(source) {
            if data.is_empty() {
                continue;
            }
            if target.device() == Device::Cpu && target.kind() == Kind::Float && target.is_contiguous() && cfg!(target_endian = "little") {
                // SAFETY: the target is a contiguous CPU f32 tensor of exactly this shape (checked
                // above), so its storage holds data.len() bytes; the source is a separate buffer.
                unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), target.data_ptr() as *mut u8, data.len()) };
            } else {
                target.shallow_clone().copy_(&Tensor::from_data_size(data, &target.size(), Kind::Float));
            }
        }
    });
    Ok(())
}
