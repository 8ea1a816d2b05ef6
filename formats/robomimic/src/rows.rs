//! Copying row ranges of a dataset (the segments of a cut demo) into new datasets with the
//! source's datatype, creation properties and attributes: through the direct chunk engine
//! (`chunks`) where the filters allow, else through libhdf5's hyperslab reads and writes. It
//! sits above both `h5` (the raw HDF5 helpers) and `chunks`, which need only `h5`.

use hdf5::{Dataset, Location};
use hdf5_sys::h5::hsize_t;
use std::os::raw::c_void;

use hdf5_sys::h5d::{H5Dget_space, H5Dread, H5Dvlen_reclaim, H5Dwrite};
use hdf5_sys::h5p::H5P_DEFAULT;
use hdf5_sys::h5s::{H5S_seloper_t, H5Screate_simple, H5Sselect_hyperslab};

use crate::chunks::{self, ChunkWriter};
use crate::h5::{check, check_id, copy_attributes, create_row_slice, RawError, RawResult, RowSlice};

/// Bytes moved per read/write call when copying rows: large enough to amortise the call,
/// small enough that memory stays bounded however long an episode is.
const COPY_BLOCK_BYTES: usize = 64 << 20;

/// Creates `dst_parent/name` as rows `[start, end)` of `src`: same datatype, creation
/// properties and every attribute (see `create_row_slice`).
#[cfg(test)]
pub fn copy_rows(src: &Dataset, dst_parent: &Location, name: &str, start: usize, end: usize) -> RawResult<()> {
    let writer = ChunkWriter::new();
    copy_row_ranges(src, &[(dst_parent.clone(), name.to_string(), start, end)], &writer)?;
    writer.finish()
}

/// Copies several row ranges of one source dataset (the segments of a demo, in order) into
/// new datasets, each with the source's datatype, creation properties and attributes.
///
/// Deflate / shuffle chunked data goes through `chunks::copy_ranges_direct`, which moves
/// stored chunks itself, decodes each once, (de)compresses on every core and hands the
/// chunks to `writer`, so writing overlaps the next dataset's work; anything else goes
/// through libhdf5's hyperslab reads and writes in whole destination chunks. Data reaches
/// the file only once `writer.finish()` has returned.
pub fn copy_row_ranges(
    src: &Dataset,
    targets: &[(Location, String, usize, usize)],
    writer: &ChunkWriter,
) -> RawResult<()> {
    let slices: Vec<RowSlice> = targets
        .iter()
        .map(|(parent, name, start, end)| create_row_slice(src, parent, name, *start, *end))
        .collect::<RawResult<_>>()?;
    let direct: Vec<chunks::Target> = slices
        .iter()
        .zip(targets)
        .map(|(slice, (_, _, start, end))| chunks::Target { slice, start: *start, end: *end })
        .collect();
    if !chunks::copy_ranges_direct(src, &direct, writer)? {
        for (slice, (_, name, start, end)) in slices.iter().zip(targets) {
            copy_rows_through_hdf5(src, slice, name, *start, *end)?;
        }
    }
    for (slice, (_, name, _, _)) in slices.iter().zip(targets) {
        // A second reference for the high-level type, which releases it when dropped.
        let id = slice.out.0;
        // SAFETY: the id is the live dataset the row slice owns; the extra reference is the one `from_id` takes over.
        hdf5::sync::sync(|| unsafe { hdf5_sys::h5i::H5Iinc_ref(id) });
        // SAFETY: the id is a valid dataset id with the reference taken just above, which the Dataset releases.
        let out: Dataset = unsafe { hdf5::from_id(id) }.map_err(|e| RawError(format!("{name}: {e}")))?;
        copy_attributes(src, &out, &[])?;
    }
    Ok(())
}

fn copy_rows_through_hdf5(src: &Dataset, slice: &RowSlice, name: &str, start: usize, end: usize) -> RawResult<()> {
    let what = format!("copy rows {start}..{end} into {name}");
    let rows = end - start;
    let dims = &slice.dims;
    let mut block_rows = (COPY_BLOCK_BYTES / slice.step_bytes.max(1)).max(1);
    if let Some(chunk) = &slice.out_chunk {
        // Write whole destination chunks per call, so none is compressed twice.
        let c0 = chunk[0].max(1) as usize;
        block_rows = (block_rows / c0).max(1) * c0;
    }
    // SAFETY: the buffer holds n rows of step_bytes each, the memory space describes exactly those n rows, both selections have the dataset's rank; variable-length data is reclaimed with the same type and space; under hdf5::sync.
    hdf5::sync::sync(|| unsafe {
        let mut buf: Vec<u8> = Vec::new();
        let mut done = 0usize;
        while done < rows {
            let n = block_rows.min(rows - done);
            buf.resize(n * slice.step_bytes, 0);
            let mut count = dims.clone();
            count[0] = n as hsize_t;
            let mut src_offset = vec![0 as hsize_t; dims.len()];
            src_offset[0] = (start + done) as hsize_t;
            let mut dst_offset = vec![0 as hsize_t; dims.len()];
            dst_offset[0] = done as hsize_t;
            let mem = check_id(H5Screate_simple(count.len() as i32, count.as_ptr(), std::ptr::null()), &what)?;
            let file_sel = check_id(H5Dget_space(src.id()), &what)?;
            check(
                H5Sselect_hyperslab(
                    file_sel.0,
                    H5S_seloper_t::H5S_SELECT_SET,
                    src_offset.as_ptr(),
                    std::ptr::null(),
                    count.as_ptr(),
                    std::ptr::null(),
                ),
                &what,
            )?;
            let dst_sel = check_id(H5Dget_space(slice.out.0), &what)?;
            check(
                H5Sselect_hyperslab(
                    dst_sel.0,
                    H5S_seloper_t::H5S_SELECT_SET,
                    dst_offset.as_ptr(),
                    std::ptr::null(),
                    count.as_ptr(),
                    std::ptr::null(),
                ),
                &what,
            )?;
            check(
                H5Dread(src.id(), slice.dtype.0, mem.0, file_sel.0, H5P_DEFAULT, buf.as_mut_ptr() as *mut c_void),
                &what,
            )?;
            let written =
                H5Dwrite(slice.out.0, slice.dtype.0, mem.0, dst_sel.0, H5P_DEFAULT, buf.as_ptr() as *const c_void);
            if slice.variable {
                H5Dvlen_reclaim(slice.dtype.0, mem.0, H5P_DEFAULT, buf.as_mut_ptr() as *mut c_void);
            }
            check(written, &what)?;
            done += n;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    //! On the real h5py-made files of ../shared/fixtures/hdf5/jhdf: gzip / LZF chunked datasets
    //! with odd chunk shapes.
    use super::*;
    use crate::h5::tests::fixture;

    #[test]
    fn copies_row_ranges_of_gzip_and_lzf_chunked_datasets_exactly() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["test_compressed_chunked_datasets_earliest.hdf5", "test_compressed_chunked_datasets_latest.hdf5"] {
            let src = hdf5::File::open(fixture(name)).unwrap();
            let out = hdf5::File::create(dir.path().join(format!("out-{name}"))).unwrap();
            for key in ["float/float32", "float/float64lzf", "int/int8", "int/int16lzf", "int/int32"] {
                let ds = src.dataset(key).unwrap();
                let leaf = key.replace('/', "_");
                copy_rows(&ds, &out, &leaf, 2, 6).unwrap();
                let copy = out.dataset(&leaf).unwrap();
                assert_eq!(copy.shape(), vec![4, 5], "{name}: {key}");
                let values: Vec<f64> = copy.read_raw().unwrap();
                let expected: Vec<f64> = (10..30).map(|v| v as f64).collect();
                assert_eq!(values, expected, "{name}: {key}");
                assert_eq!(copy.filters(), ds.filters(), "{name}: {key} keeps its filters");
                assert_eq!(
                    copy.dtype().unwrap().to_descriptor().unwrap(),
                    ds.dtype().unwrap().to_descriptor().unwrap()
                );
                let (src_chunk, out_chunk) = (ds.chunk().unwrap(), copy.chunk().unwrap());
                assert_eq!(out_chunk[0], src_chunk[0].min(4), "{name}: {key}");
                assert_eq!(out_chunk[1..], src_chunk[1..], "{name}: {key}");
            }
        }
    }
}
