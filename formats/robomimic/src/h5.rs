//! Byte-exact HDF5 operations the high-level bindings do not offer: copying attributes and
//! row ranges of datasets with their stored types, creation properties (chunking, filters,
//! fill value) and every attribute, and reading strings of any HDF5 string kind.
//!
//! Everything here moves data in the *file* datatype, never through a conversion, so a copy
//! keeps the exact dtype, byte order and string kind of the source.

use std::ffi::{CStr, CString};
use std::os::raw::{c_char, c_void};

use hdf5::{Dataset, Location};
use hdf5_sys::h5::hsize_t;
use hdf5_sys::h5a::{H5Acreate2, H5Aget_space, H5Aget_type, H5Aopen, H5Aread, H5Awrite};
use hdf5_sys::h5d::{
    H5D_layout_t, H5Dcreate2, H5Dget_create_plist, H5Dget_space, H5Dget_type, H5Dread, H5Dvlen_reclaim, H5Dwrite,
};
use hdf5_sys::h5i::{hid_t, H5Idec_ref};
use hdf5_sys::h5p::{H5Pcopy, H5Pget_chunk, H5Pget_layout, H5Pset_chunk, H5P_DEFAULT};
use hdf5_sys::h5s::{
    H5S_class_t, H5Screate_simple, H5Sget_simple_extent_dims, H5Sget_simple_extent_ndims, H5Sget_simple_extent_type,
    H5S_ALL, H5S_UNLIMITED,
};
use hdf5_sys::h5t::{
    H5T_class_t, H5T_cset_t, H5T_str_t, H5Tcopy, H5Tget_class, H5Tget_member_type, H5Tget_nmembers, H5Tget_size,
    H5Tget_super, H5Tis_variable_str, H5Tset_cset, H5Tset_size, H5Tset_strpad,
};

/// An HDF5 identifier released when dropped.
pub struct OwnedId(pub hid_t);

impl Drop for OwnedId {
    fn drop(&mut self) {
        if self.0 > 0 {
            // SAFETY: the id is one this OwnedId owns (positive, not yet released); the call is made under hdf5::sync, as libhdf5 is not thread-safe.
            hdf5::sync::sync(|| unsafe {
                H5Idec_ref(self.0);
            });
        }
    }
}

/// The failure of a raw HDF5 call, with what we were doing.
#[derive(Debug)]
pub struct RawError(pub String);

impl std::fmt::Display for RawError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RawError {}

pub type RawResult<T> = Result<T, RawError>;

pub(crate) fn check_id(id: hid_t, what: &str) -> RawResult<OwnedId> {
    if id < 0 {
        Err(RawError(format!("HDF5 could not {what}")))
    } else {
        Ok(OwnedId(id))
    }
}

pub(crate) fn check(status: i32, what: &str) -> RawResult<()> {
    if status < 0 {
        Err(RawError(format!("HDF5 could not {what}")))
    } else {
        Ok(())
    }
}

fn cstring(name: &str) -> RawResult<CString> {
    CString::new(name).map_err(|_| RawError(format!("name {name:?} contains a NUL byte")))
}

/// True when values of this type hold pointers to heap data (variable-length strings or
/// sequences, possibly inside compounds or arrays) that HDF5 must free after a read.
fn has_variable_data(type_id: hid_t) -> bool {
    // SAFETY: type queries on a datatype id the caller keeps alive; member and super types are released by OwnedId.
    unsafe {
        match H5Tget_class(type_id) {
            H5T_class_t::H5T_VLEN => true,
            H5T_class_t::H5T_STRING => H5Tis_variable_str(type_id) > 0,
            H5T_class_t::H5T_COMPOUND => (0..H5Tget_nmembers(type_id).max(0) as u32).any(|i| {
                let member = OwnedId(H5Tget_member_type(type_id, i));
                member.0 > 0 && has_variable_data(member.0)
            }),
            H5T_class_t::H5T_ARRAY => {
                let base = OwnedId(H5Tget_super(type_id));
                base.0 > 0 && has_variable_data(base.0)
            }
            _ => false,
        }
    }
}

/// Dimensions of a dataspace; empty for a scalar, None for a null (empty) dataspace.
fn space_dims(space: hid_t) -> RawResult<Option<(Vec<hsize_t>, Vec<hsize_t>)>> {
    // SAFETY: dataspace queries on an id the caller keeps alive; `dims` and `max` are sized from the rank HDF5 reports.
    unsafe {
        match H5Sget_simple_extent_type(space) {
            H5S_class_t::H5S_NULL => return Ok(None),
            H5S_class_t::H5S_SCALAR => return Ok(Some((vec![], vec![]))),
            _ => {}
        }
        let ndims = H5Sget_simple_extent_ndims(space);
        if ndims < 0 {
            return Err(RawError("HDF5 could not read a dataspace".into()));
        }
        let mut dims = vec![0; ndims as usize];
        let mut maxdims = vec![0; ndims as usize];
        check(
            H5Sget_simple_extent_dims(space, dims.as_mut_ptr(), maxdims.as_mut_ptr()),
            "read the dimensions of a dataspace",
        )?;
        Ok(Some((dims, maxdims)))
    }
}

/// Copies every attribute of `src` onto `dst`, in the stored datatype, except those named
/// in `skip`. Attributes already on `dst` with the same name are left alone.
pub fn copy_attributes(src: &Location, dst: &Location, skip: &[&str]) -> RawResult<()> {
    let names = src.attr_names().map_err(|e| RawError(format!("listing attributes: {e}")))?;
    let existing = dst.attr_names().unwrap_or_default();
    for name in names {
        if skip.contains(&name.as_str()) || existing.contains(&name) {
            continue;
        }
        copy_attribute(src.id(), dst.id(), &name)?;
    }
    Ok(())
}

fn copy_attribute(src: hid_t, dst: hid_t, name: &str) -> RawResult<()> {
    let cname = cstring(name)?;
    // SAFETY: every id comes from HDF5 here and is released by OwnedId; the buffer is sized from the attribute's dataspace and stored type, and variable-length data is reclaimed with the same type and space.
    hdf5::sync::sync(|| unsafe {
        let what = format!("copy attribute {name}");
        let attr = check_id(H5Aopen(src, cname.as_ptr(), H5P_DEFAULT), &what)?;
        let dtype = check_id(H5Aget_type(attr.0), &what)?;
        let space = check_id(H5Aget_space(attr.0), &what)?;
        let count = match space_dims(space.0)? {
            None => 0,
            Some((dims, _)) => dims.iter().product::<hsize_t>() as usize,
        };
        let elem = H5Tget_size(dtype.0);
        let mut buf = vec![0u8; (count * elem).max(1)];
        let out = check_id(H5Acreate2(dst, cname.as_ptr(), dtype.0, space.0, H5P_DEFAULT, H5P_DEFAULT), &what)?;
        if count > 0 {
            check(H5Aread(attr.0, dtype.0, buf.as_mut_ptr() as *mut c_void), &what)?;
            let written = H5Awrite(out.0, dtype.0, buf.as_ptr() as *const c_void);
            if has_variable_data(dtype.0) {
                H5Dvlen_reclaim(dtype.0, space.0, H5P_DEFAULT, buf.as_mut_ptr() as *mut c_void);
            }
            check(written, &what)?;
        }
        Ok(())
    })
}

/// Storage layout facts of a dataset, for `info` and for choosing a copy strategy.
#[derive(Clone, Debug, PartialEq)]
pub struct Storage {
    pub chunks: Option<Vec<usize>>,
    pub filters: Vec<String>,
}

pub fn storage(ds: &Dataset) -> Storage {
    let filters = ds.filters().iter().map(|f| format!("{f:?}")).collect();
    Storage { chunks: ds.chunk(), filters }
}

/// A new dataset shaped like `src` with `rows` rows, before any data is written.
pub(crate) struct RowSlice {
    /// Shared with the chunk writer thread, which may still be writing after we return.
    pub out: std::sync::Arc<OwnedId>,
    pub dtype: OwnedId,
    /// Source dimensions.
    pub dims: Vec<hsize_t>,
    /// Chunk shape of the source and of the output (first dimension possibly clamped).
    pub src_chunk: Option<Vec<hsize_t>>,
    pub out_chunk: Option<Vec<hsize_t>>,
    /// Bytes of one row (one step).
    pub step_bytes: usize,
    pub variable: bool,
}

/// Creates `dst_parent/name` with the datatype, creation properties (chunk shape, filter
/// pipeline, fill value) and trailing dimensions of `src`, and `rows` rows.
///
/// The chunk's first dimension is clamped to the new length when the segment is shorter
/// than one chunk, because HDF5 refuses a chunk larger than a fixed-size dataset; that is
/// the only property that can differ from the source.
/// What gzip can expand stored bytes to at most (deflate's limit is about 1032:1), with room.
const MAX_EXPANSION: u64 = 1100;

/// A dataset's shape is the file's claim: before it sizes a buffer, the bytes it claims are
/// checked against the bytes the file stores for it, which no filter expands more than deflate
/// can. A flipped bit in a dataspace message once made a five-row copy read 4.7 GB for 73 s
/// (the corruption campaign, robomimic mutant 256 of seed 2).
pub(crate) fn check_plausible_size(ds: &Dataset) -> RawResult<()> {
    let element = ds.dtype().map_err(|e| RawError(format!("reading the datatype: {e}")))?.size() as u64;
    let claimed = ds.shape().iter().try_fold(element, |acc, &d| acc.checked_mul(d as u64));
    let stored = ds.storage_size();
    let room = stored.saturating_mul(MAX_EXPANSION).saturating_add(16 << 20);
    match claimed {
        Some(bytes) if bytes <= room => Ok(()),
        _ => Err(RawError(format!(
            "its shape {:?} claims {} bytes, but the file stores {stored} bytes for it (a damaged dataset header?)",
            ds.shape(),
            claimed.map_or("more than 2^64".to_string(), |b| b.to_string())
        ))),
    }
}

pub(crate) fn create_row_slice(
    src: &Dataset,
    dst_parent: &Location,
    name: &str,
    start: usize,
    end: usize,
) -> RawResult<RowSlice> {
    check_plausible_size(src)?;
    let cname = cstring(name)?;
    let rows = end - start;
    let what = format!("create {name}");
    // SAFETY: ids come from HDF5 (checked, released by OwnedId); the creation property list is a copy of the source's; dims and chunk arrays have the dataspace's rank.
    hdf5::sync::sync(|| unsafe {
        let dtype = check_id(H5Dget_type(src.id()), &what)?;
        let space = check_id(H5Dget_space(src.id()), &what)?;
        let (dims, maxdims) = space_dims(space.0)?
            .filter(|(d, _)| !d.is_empty())
            .ok_or_else(|| RawError(format!("{name} has no rows to slice")))?;
        if end as hsize_t > dims[0] || start > end {
            return Err(RawError(format!("rows {start}..{end} are outside {name}, which has {} rows", dims[0])));
        }
        let dcpl = check_id(H5Pcopy(check_id(H5Dget_create_plist(src.id()), &what)?.0), &what)?;
        let mut step_bytes = H5Tget_size(dtype.0);
        for d in &dims[1..] {
            step_bytes *= *d as usize;
        }
        let mut out_dims = dims.clone();
        out_dims[0] = rows as hsize_t;
        let mut out_max = maxdims.clone();
        if out_max[0] != H5S_UNLIMITED {
            out_max[0] = rows as hsize_t;
        }
        let (mut src_chunk, mut out_chunk) = (None, None);
        if H5Pget_layout(dcpl.0) == H5D_layout_t::H5D_CHUNKED {
            let mut chunk = vec![0 as hsize_t; dims.len()];
            let n = H5Pget_chunk(dcpl.0, chunk.len() as i32, chunk.as_mut_ptr());
            if n as usize == dims.len() {
                src_chunk = Some(chunk.clone());
                if rows > 0 && chunk[0] > rows as hsize_t && out_max[0] != H5S_UNLIMITED {
                    chunk[0] = rows as hsize_t;
                    check(H5Pset_chunk(dcpl.0, chunk.len() as i32, chunk.as_ptr()), &what)?;
                }
                out_chunk = Some(chunk);
            }
        }
        let out_space = check_id(H5Screate_simple(out_dims.len() as i32, out_dims.as_ptr(), out_max.as_ptr()), &what)?;
        let out = check_id(
            H5Dcreate2(dst_parent.id(), cname.as_ptr(), dtype.0, out_space.0, H5P_DEFAULT, dcpl.0, H5P_DEFAULT),
            &what,
        )?;
        let variable = has_variable_data(dtype.0);
        Ok(RowSlice { out: std::sync::Arc::new(out), dtype, dims, src_chunk, out_chunk, step_bytes, variable })
    })
}

/// Reads a 1-D dataset of strings of any HDF5 string kind (fixed-length NULLPAD / NULLTERM /
/// SPACEPAD, or variable-length), as robomimic masks come in both.
pub fn read_string_array(ds: &Dataset) -> RawResult<Vec<String>> {
    let what = "read a string dataset";
    // SAFETY: ids come from HDF5 (checked, released by OwnedId); the read buffer is sized from the dataspace and the type size, variable-length strings are read as pointers and reclaimed.
    hdf5::sync::sync(|| unsafe {
        let dtype = check_id(H5Dget_type(ds.id()), what)?;
        if H5Tget_class(dtype.0) != H5T_class_t::H5T_STRING {
            return Err(RawError("expected a dataset of strings".into()));
        }
        let space = check_id(H5Dget_space(ds.id()), what)?;
        let count = match space_dims(space.0)? {
            None => 0,
            Some((dims, _)) => dims.iter().product::<hsize_t>() as usize,
        };
        if count == 0 {
            return Ok(vec![]);
        }
        if H5Tis_variable_str(dtype.0) > 0 {
            let mut ptrs: Vec<*mut c_char> = vec![std::ptr::null_mut(); count];
            check(H5Dread(ds.id(), dtype.0, H5S_ALL, H5S_ALL, H5P_DEFAULT, ptrs.as_mut_ptr() as *mut c_void), what)?;
            let strings = ptrs
                .iter()
                .map(|p| if p.is_null() { Ok(String::new()) } else { decode_text(CStr::from_ptr(*p).to_bytes()) })
                .collect();
            H5Dvlen_reclaim(dtype.0, space.0, H5P_DEFAULT, ptrs.as_mut_ptr() as *mut c_void);
            strings
        } else {
            let size = H5Tget_size(dtype.0);
            let mut buf = vec![0u8; count * size];
            check(H5Dread(ds.id(), dtype.0, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.as_mut_ptr() as *mut c_void), what)?;
            buf.chunks_exact(size).map(|b| decode_text(trim_padding(b))).collect()
        }
    })
}

fn trim_padding(bytes: &[u8]) -> &[u8] {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    let mut s = &bytes[..end];
    while let Some((last, rest)) = s.split_last() {
        if *last == b' ' {
            s = rest;
        } else {
            break;
        }
    }
    s
}

fn decode_text(bytes: &[u8]) -> RawResult<String> {
    String::from_utf8(bytes.to_vec())
        .map_err(|_| RawError(format!("string is not valid UTF-8: {:?}", String::from_utf8_lossy(bytes))))
}

/// Writes names as a 1-D fixed-length ASCII byte-string dataset, NULLPAD, sized to the longest
/// name: exactly what robomimic's `np.array(names, dtype='S')` produces.
pub fn write_fixed_string_array(parent: &Location, name: &str, values: &[String]) -> RawResult<()> {
    let cname = cstring(name)?;
    let width = values.iter().map(|v| v.len()).max().unwrap_or(0).max(1);
    let mut buf = vec![0u8; values.len() * width];
    for (slot, v) in buf.chunks_exact_mut(width).zip(values) {
        slot[..v.len()].copy_from_slice(v.as_bytes());
    }
    let what = format!("write string dataset {name}");
    // SAFETY: the buffer holds values.len() * width bytes, exactly the fixed-length string type and dataspace created here; ids are checked and released by OwnedId.
    hdf5::sync::sync(|| unsafe {
        let dtype = check_id(H5Tcopy(*hdf5::globals::H5T_C_S1), &what)?;
        check(H5Tset_size(dtype.0, width), &what)?;
        check(H5Tset_strpad(dtype.0, H5T_str_t::H5T_STR_NULLPAD), &what)?;
        check(H5Tset_cset(dtype.0, H5T_cset_t::H5T_CSET_ASCII), &what)?;
        let dims = [values.len() as hsize_t];
        let space = check_id(H5Screate_simple(1, dims.as_ptr(), std::ptr::null()), &what)?;
        let ds = check_id(
            H5Dcreate2(parent.id(), cname.as_ptr(), dtype.0, space.0, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
            &what,
        )?;
        if !values.is_empty() {
            check(H5Dwrite(ds.0, dtype.0, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.as_ptr() as *const c_void), &what)?;
        }
        Ok(())
    })
}

/// Reads a scalar (or single-element) string attribute of any string kind.
pub fn read_string_attr(loc: &Location, name: &str) -> RawResult<String> {
    let cname = cstring(name)?;
    let what = format!("read attribute {name}");
    // SAFETY: ids come from HDF5 (checked, released by OwnedId); the buffer is sized from the attribute's type and dataspace, variable-length data reclaimed.
    hdf5::sync::sync(|| unsafe {
        let attr = check_id(H5Aopen(loc.id(), cname.as_ptr(), H5P_DEFAULT), &what)?;
        let dtype = check_id(H5Aget_type(attr.0), &what)?;
        if H5Tget_class(dtype.0) != H5T_class_t::H5T_STRING {
            return Err(RawError(format!("attribute {name} is not a string")));
        }
        let space = check_id(H5Aget_space(attr.0), &what)?;
        let count = match space_dims(space.0)? {
            None => 0,
            Some((dims, _)) => dims.iter().product::<hsize_t>() as usize,
        };
        if count != 1 {
            return Err(RawError(format!("attribute {name} holds {count} strings, expected one")));
        }
        if H5Tis_variable_str(dtype.0) > 0 {
            let mut ptr: *mut c_char = std::ptr::null_mut();
            check(H5Aread(attr.0, dtype.0, &mut ptr as *mut _ as *mut c_void), &what)?;
            let text = if ptr.is_null() { Ok(String::new()) } else { decode_text(CStr::from_ptr(ptr).to_bytes()) };
            H5Dvlen_reclaim(dtype.0, space.0, H5P_DEFAULT, &mut ptr as *mut _ as *mut c_void);
            text
        } else {
            let size = H5Tget_size(dtype.0);
            let mut buf = vec![0u8; size];
            check(H5Aread(attr.0, dtype.0, buf.as_mut_ptr() as *mut c_void), &what)?;
            decode_text(trim_padding(&buf))
        }
    })
}

/// Writes (or replaces) an integer attribute, keeping the integer type an existing attribute
/// of that name has, so recomputed totals do not change dtype.
pub fn write_int_attr(loc: &Location, name: &str, value: i64) -> RawResult<()> {
    let existing = loc.attr(name).ok().and_then(|a| a.dtype().ok()).and_then(|t| t.to_descriptor().ok());
    if existing.is_some() {
        loc.delete_attr(name).map_err(|e| RawError(format!("replacing {name}: {e}")))?;
    }
    use hdf5::types::{IntSize, TypeDescriptor};
    let result = match existing {
        Some(TypeDescriptor::Integer(IntSize::U1)) => {
            loc.new_attr::<i8>().create(name).and_then(|a| a.write_scalar(&(value as i8)))
        }
        Some(TypeDescriptor::Integer(IntSize::U2)) => {
            loc.new_attr::<i16>().create(name).and_then(|a| a.write_scalar(&(value as i16)))
        }
        Some(TypeDescriptor::Integer(IntSize::U4)) => {
            loc.new_attr::<i32>().create(name).and_then(|a| a.write_scalar(&(value as i32)))
        }
        Some(TypeDescriptor::Unsigned(IntSize::U1)) => {
            loc.new_attr::<u8>().create(name).and_then(|a| a.write_scalar(&(value as u8)))
        }
        Some(TypeDescriptor::Unsigned(IntSize::U2)) => {
            loc.new_attr::<u16>().create(name).and_then(|a| a.write_scalar(&(value as u16)))
        }
        Some(TypeDescriptor::Unsigned(IntSize::U4)) => {
            loc.new_attr::<u32>().create(name).and_then(|a| a.write_scalar(&(value as u32)))
        }
        Some(TypeDescriptor::Unsigned(IntSize::U8)) => {
            loc.new_attr::<u64>().create(name).and_then(|a| a.write_scalar(&(value as u64)))
        }
        _ => loc.new_attr::<i64>().create(name).and_then(|a| a.write_scalar(&value)),
    };
    result.map_err(|e| RawError(format!("writing attribute {name}: {e}")))
}

/// Writes (or replaces) a scalar variable-length UTF-8 string attribute, as h5py writes a
/// Python `str`.
pub fn write_string_attr(loc: &Location, name: &str, value: &str) -> RawResult<()> {
    if loc.attr(name).is_ok() {
        loc.delete_attr(name).map_err(|e| RawError(format!("replacing {name}: {e}")))?;
    }
    let text: hdf5::types::VarLenUnicode =
        value.parse().map_err(|_| RawError(format!("attribute {name}: text contains a NUL byte")))?;
    loc.new_attr::<hdf5::types::VarLenUnicode>()
        .create(name)
        .and_then(|a| a.write_scalar(&text))
        .map_err(|e| RawError(format!("writing attribute {name}: {e}")))
}

/// The neutral dtype of a numeric HDF5 type (h5py stores numpy bool as an int8 enum
/// FALSE/TRUE); None for strings, compounds and other kinds the neutral model does not hold
/// as numbers.
pub fn neutral_dtype(ds: &Dataset) -> Option<scizor_episode::DType> {
    use hdf5::types::{FloatSize, IntSize, TypeDescriptor as T};
    use scizor_episode::DType;
    match ds.dtype().ok()?.to_descriptor().ok()? {
        T::Boolean => Some(DType::Bool),
        T::Integer(IntSize::U1) => Some(DType::I8),
        T::Integer(IntSize::U2) => Some(DType::I16),
        T::Integer(IntSize::U4) => Some(DType::I32),
        T::Integer(IntSize::U8) => Some(DType::I64),
        T::Unsigned(IntSize::U1) => Some(DType::U8),
        T::Unsigned(IntSize::U2) => Some(DType::U16),
        T::Unsigned(IntSize::U4) => Some(DType::U32),
        T::Unsigned(IntSize::U8) => Some(DType::U64),
        // hdf5-metno's FloatSize has a U2 variant only with its `f16` feature, which this build
        // leaves off; with it on, the `_` arm below would be reachable again.
        #[allow(unreachable_patterns)]
        T::Float(FloatSize::U4) => Some(DType::F32),
        T::Float(FloatSize::U8) => Some(DType::F64),
        _ => None,
    }
}

/// Reads a whole numeric dataset as little-endian bytes of its neutral dtype, converting
/// byte order through HDF5 where the file differs. Memory is bounded by the dataset, which
/// in robomimic is one demo's column.
pub fn read_numeric(ds: &Dataset) -> RawResult<(scizor_episode::DType, Vec<u8>)> {
    use scizor_episode::DType;
    check_plausible_size(ds)?;
    let dtype = neutral_dtype(ds).ok_or_else(|| RawError("not a numeric dataset".into()))?;
    let fail = |e: hdf5::Error| RawError(format!("reading values: {e}"));
    macro_rules! read_as {
        ($t:ty) => {
            ds.read_raw::<$t>().map_err(fail)?.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()
        };
    }
    let bytes = match dtype {
        DType::Bool => ds.read_raw::<bool>().map_err(fail)?.iter().map(|b| u8::from(*b)).collect(),
        DType::U8 => read_as!(u8),
        DType::U16 => read_as!(u16),
        DType::U32 => read_as!(u32),
        DType::U64 => read_as!(u64),
        DType::I8 => read_as!(i8),
        DType::I16 => read_as!(i16),
        DType::I32 => read_as!(i32),
        DType::I64 => read_as!(i64),
        DType::F32 => read_as!(f32),
        DType::F64 => read_as!(f64),
        DType::F16 => return Err(RawError("float16 datasets are not read into the neutral model yet".into())),
    };
    Ok((dtype, bytes))
}

#[cfg(test)]
pub(crate) mod tests {
    //! On the real h5py-made files of ../shared/fixtures/hdf5/jhdf: every string kind robomimic
    //! masks and attributes come in, and gzip / LZF chunked datasets with odd chunk shapes.
    use super::*;
    use std::path::PathBuf;

    /// A file of ../shared/fixtures/hdf5/jhdf (the unit tests of `rows` read them too).
    pub(crate) fn fixture(name: &str) -> PathBuf {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/hdf5/jhdf").join(name);
        assert!(path.exists(), "fixture {} not found (../shared/fixtures beside the project)", path.display());
        path
    }

    fn expected_strings() -> Vec<String> {
        (0..10).map(|i| format!("string number {i}")).collect()
    }

    #[test]
    fn reads_fixed_and_variable_length_strings_of_real_files() {
        for name in ["test_string_datasets_earliest.hdf5", "test_string_datasets_latest.hdf5"] {
            let file = hdf5::File::open(fixture(name)).unwrap();
            for key in
                ["fixed_length_ascii", "fixed_length_ascii_1_char", "variable_length_ascii", "variable_length_utf8"]
            {
                let ds = file.dataset(key).unwrap();
                assert_eq!(read_string_array(&ds).unwrap(), expected_strings(), "{name}: {key}");
            }
        }
    }

    #[test]
    fn reads_fixed_length_utf8_as_jhdf_expects() {
        let file = hdf5::File::open(fixture("utf8-fixed-length.hdf5")).unwrap();
        let values = read_string_array(&file.dataset("a0").unwrap()).unwrap();
        let last: Vec<char> = values.iter().map(|v| v.chars().last().unwrap()).collect();
        assert_eq!(last, vec!['3', '1', '0', '0', '0', '6', '2', '5', '0', '5']);
        assert!(values.iter().all(|v| v.starts_with("att-1ä@µÜß?")), "{values:?}");
    }

    #[test]
    fn copies_attributes_of_every_kind_from_a_real_file() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["test_attribute_earliest.hdf5", "test_attribute_latest.hdf5"] {
            let src = hdf5::File::open(fixture(name)).unwrap().group("test_group").unwrap();
            let out = hdf5::File::create(dir.path().join(format!("attrs-{name}"))).unwrap().create_group("g").unwrap();
            copy_attributes(&src, &out, &["1D_object_references"]).unwrap();
            let mut copied = out.attr_names().unwrap();
            copied.sort();
            assert_eq!(copied.len(), 13, "{name}: {copied:?}");
            assert!(!copied.contains(&"1D_object_references".to_string()), "skip list honoured");
            for attr in &copied {
                let (a, b) = (src.attr(attr).unwrap(), out.attr(attr).unwrap());
                assert_eq!(a.shape(), b.shape(), "{name}: {attr}");
                assert_eq!(
                    a.dtype().unwrap().to_descriptor().ok(),
                    b.dtype().unwrap().to_descriptor().ok(),
                    "{name}: {attr}"
                );
                if let (Ok(x), Ok(y)) = (a.read_raw::<f64>(), b.read_raw::<f64>()) {
                    assert_eq!(
                        x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "{name}: {attr}"
                    );
                }
            }
            assert_eq!(
                read_string_attr(&out, "scalar_string").unwrap(),
                read_string_attr(&src, "scalar_string").unwrap()
            );
            assert_eq!(read_string_attr(&out, "scalar_string").unwrap(), "hello");
            let grid: Vec<hdf5::types::VarLenUnicode> = out.attr("2d_string").unwrap().read_raw().unwrap();
            let expected: Vec<hdf5::types::VarLenUnicode> = src.attr("2d_string").unwrap().read_raw().unwrap();
            assert_eq!(grid, expected);
            assert_eq!(out.attr("scalar_int").unwrap().read_scalar::<i64>().unwrap(), 123);
        }
    }
}
