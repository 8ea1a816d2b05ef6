//! Direct chunk copies: cutting rows out of deflate / shuffle chunked datasets without
//! libhdf5's filter pipeline.
//!
//! Cutting a demo at frame s re-chunks every dataset from row s, so stored chunks rarely line
//! up and must be decompressed and recompressed; that work dominates a prune (a plain h5py
//! script spends nearly all its time in zlib). Here the stored chunks are read as bytes
//! (H5Dread_chunk), inflated and deflated with libdeflate on every core (rayon), and written
//! as bytes (H5Dwrite_chunk). A chunk whose rows line up exactly is copied without being
//! decoded at all. The output has the same chunk shape and the same filter pipeline with the
//! same parameters, so any HDF5 reader decodes the same values; only the compressed bytes
//! differ from what zlib would have produced.

use std::cell::RefCell;
use std::collections::HashMap;
use std::os::raw::c_void;
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

use hdf5::filters::Filter;
use hdf5::Dataset;
use hdf5_sys::h5::{haddr_t, hsize_t};
use hdf5_sys::h5d::{H5Dget_chunk_info_by_coord, H5Dread_chunk, H5Dwrite_chunk};
use hdf5_sys::h5p::H5P_DEFAULT;
use hdf5_sys::h5t::H5Tget_size;
use libdeflater::{CompressionLvl, Compressor, Decompressor};
use rayon::prelude::*;

use crate::h5::{OwnedId, RawError, RawResult, RowSlice};

/// Raw bytes gathered per round trip to libhdf5; bounds memory whatever the demo length.
const BLOCK_BYTES: usize = 32 << 20;
const HADDR_UNDEF: haddr_t = haddr_t::MAX;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Stage {
    Shuffle,
    Deflate(i32),
}

/// The filter pipeline, when every filter in it is one this engine implements.
fn pipeline(ds: &Dataset) -> Option<Vec<Stage>> {
    ds.filters()
        .into_iter()
        .map(|f| match f {
            Filter::Shuffle => Some(Stage::Shuffle),
            Filter::Deflate(level) if (1..=9).contains(&level) => Some(Stage::Deflate(level as i32)),
            _ => None,
        })
        .collect()
}

thread_local! {
    static COMPRESSORS: RefCell<HashMap<i32, Compressor>> = RefCell::new(HashMap::new());
    static DECOMPRESSOR: RefCell<Decompressor> = RefCell::new(Decompressor::new());
}

/// Transposes a `rows` x `cols` byte matrix: HDF5's shuffle filter is the transpose of the
/// (elements x element bytes) matrix, and unshuffling the transpose back.
fn transpose_bytes(data: &[u8], rows: usize, cols: usize) -> Vec<u8> {
    let mut out = data.to_vec();
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = data[r * cols + c];
        }
    }
    out
}

fn shuffle(data: &[u8], elem: usize) -> Vec<u8> {
    transpose_bytes(data, data.len() / elem, elem)
}

fn unshuffle(data: &[u8], elem: usize) -> Vec<u8> {
    transpose_bytes(data, elem, data.len() / elem)
}

/// Undoes the pipeline on a stored chunk. Bit i of `mask` set means stage i was skipped
/// when the chunk was written (HDF5 skips an optional filter that would not shrink it).
fn decode(stored: &[u8], mask: u32, stages: &[Stage], elem: usize, chunk_bytes: usize) -> RawResult<Vec<u8>> {
    let mut data = stored.to_vec();
    for (i, stage) in stages.iter().enumerate().rev() {
        if mask & (1 << i) != 0 {
            continue;
        }
        data = match stage {
            Stage::Shuffle => unshuffle(&data, elem),
            Stage::Deflate(_) => DECOMPRESSOR.with(|d| {
                let mut out = vec![0u8; chunk_bytes];
                let n = d
                    .borrow_mut()
                    .zlib_decompress(&data, &mut out)
                    .map_err(|e| RawError(format!("a stored chunk does not inflate: {e:?}")))?;
                out.truncate(n);
                Ok::<_, RawError>(out)
            })?,
        };
    }
    if data.len() != chunk_bytes {
        return Err(RawError(format!("a stored chunk decodes to {} bytes, expected {chunk_bytes}", data.len())));
    }
    Ok(data)
}

/// Applies the pipeline as libhdf5 would, including skipping deflate when it does not shrink
/// the chunk (the mask bit records that).
fn encode(raw: Vec<u8>, stages: &[Stage], elem: usize) -> RawResult<(Vec<u8>, u32)> {
    let mut data = raw;
    let mut mask = 0u32;
    for (i, stage) in stages.iter().enumerate() {
        match stage {
            Stage::Shuffle => data = shuffle(&data, elem),
            Stage::Deflate(level) => {
                let packed = COMPRESSORS.with(|cache| {
                    let mut cache = cache.borrow_mut();
                    let compressor = match cache.entry(*level) {
                        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::hash_map::Entry::Vacant(v) => {
                            let lvl = CompressionLvl::new(*level)
                                .map_err(|e| RawError(format!("deflate level {level}: {e:?}")))?;
                            v.insert(Compressor::new(lvl))
                        }
                    };
                    let mut out = vec![0u8; compressor.zlib_compress_bound(data.len())];
                    let n = compressor
                        .zlib_compress(&data, &mut out)
                        .map_err(|e| RawError(format!("deflate failed: {e:?}")))?;
                    out.truncate(n);
                    Ok::<_, RawError>(out)
                })?;
                if packed.len() < data.len() {
                    data = packed;
                } else {
                    mask |= 1 << i;
                }
            }
        }
    }
    Ok((data, mask))
}

/// Every combination of chunk offsets in the dimensions after the first.
fn trailing_grid(dims: &[hsize_t], chunk: &[hsize_t]) -> Vec<Vec<hsize_t>> {
    let mut grid = vec![vec![]];
    for k in 1..dims.len() {
        let steps = dims[k].div_ceil(chunk[k].max(1)).max(1);
        grid = grid
            .into_iter()
            .flat_map(|prefix| {
                (0..steps).map(move |s| {
                    let mut p = prefix.clone();
                    p.push(s * chunk[k]);
                    p
                })
            })
            .collect();
    }
    grid
}

fn offset(first: hsize_t, rest: &[hsize_t]) -> Vec<hsize_t> {
    let mut o = Vec::with_capacity(rest.len() + 1);
    o.push(first);
    o.extend_from_slice(rest);
    o
}

/// A chunk ready to write: its offset, stored bytes and filter mask.
type EncodedChunk = (Vec<hsize_t>, Vec<u8>, u32);

/// Chunks ready for one output dataset.
struct Batch {
    dataset: Arc<OwnedId>,
    chunks: Vec<EncodedChunk>,
}

/// Blocks being decoded / encoded at once; bounds memory when reading runs ahead.
const MAX_BLOCKS_IN_FLIGHT: usize = 4;

/// Runs the decode / encode work of direct copies on the rayon pool in the background and
/// writes the resulting chunks from a thread of its own. The thread that walks the demos
/// (creating datasets, reading stored chunks: libhdf5 work, which is serial) therefore never
/// waits for compression, and the cores stay busy. At most MAX_BLOCKS_IN_FLIGHT blocks are
/// pending, which keeps memory bounded.
pub struct ChunkWriter {
    queue: Option<SyncSender<RawResult<Batch>>>,
    thread: Option<JoinHandle<RawResult<()>>>,
    in_flight: Arc<(Mutex<usize>, Condvar)>,
}

impl ChunkWriter {
    pub fn new() -> Self {
        let (queue, batches) = sync_channel::<RawResult<Batch>>(8);
        let thread = std::thread::spawn(move || {
            let mut first_error = None;
            for batch in batches {
                let result = batch.and_then(|batch| {
                    hdf5::sync::sync(|| {
                        for (off, bytes, mask) in &batch.chunks {
                            // SAFETY: the dataset id is held open by the batch; `off` has the dataset's rank and `bytes` is one whole encoded chunk, which H5Dwrite_chunk stores as given; under hdf5::sync.
                            let status = unsafe {
                                H5Dwrite_chunk(
                                    batch.dataset.0,
                                    H5P_DEFAULT,
                                    *mask,
                                    off.as_ptr(),
                                    bytes.len(),
                                    bytes.as_ptr() as *const c_void,
                                )
                            };
                            if status < 0 {
                                return Err(RawError(format!("HDF5 could not write the chunk at {off:?}")));
                            }
                        }
                        Ok(())
                    })
                });
                if let (Err(e), None) = (result, &first_error) {
                    first_error = Some(e);
                }
            }
            first_error.map_or(Ok(()), Err)
        });
        Self { queue: Some(queue), thread: Some(thread), in_flight: Arc::new((Mutex::new(0), Condvar::new())) }
    }

    /// Queues the work of one block; waits while too many are pending.
    fn spawn(&self, work: impl FnOnce() -> RawResult<Vec<Batch>> + Send + 'static) {
        let Some(queue) = self.queue.clone() else { return };
        let (lock, freed) = &*self.in_flight;
        let mut pending = lock.lock().unwrap_or_else(|e| e.into_inner());
        while *pending >= MAX_BLOCKS_IN_FLIGHT {
            pending = freed.wait(pending).unwrap_or_else(|e| e.into_inner());
        }
        *pending += 1;
        drop(pending);
        let in_flight = Arc::clone(&self.in_flight);
        rayon::spawn(move || {
            match work() {
                Ok(batches) => {
                    for batch in batches {
                        let _ = queue.send(Ok(batch));
                    }
                }
                Err(e) => {
                    let _ = queue.send(Err(e));
                }
            }
            let (lock, freed) = &*in_flight;
            *lock.lock().unwrap_or_else(|e| e.into_inner()) -= 1;
            freed.notify_all();
        });
    }

    /// Waits until every queued block is encoded and written; the first error, if any.
    pub fn finish(mut self) -> RawResult<()> {
        // Pending blocks hold their own handle on the queue, so the thread ends after them.
        self.queue.take();
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(RawError("the chunk writer thread panicked".into())),
            None => Ok(()),
        }
    }
}

impl Drop for ChunkWriter {
    fn drop(&mut self) {
        self.queue.take();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// One destination of a direct copy: rows `[start, end)` of the source into `slice.out`.
pub struct Target<'a> {
    pub slice: &'a RowSlice,
    pub start: usize,
    pub end: usize,
}

/// One output row-chunk: target `target`, chunk row `j`, source rows `[from, to)`.
#[derive(Clone, Copy)]
struct Job {
    target: usize,
    j: usize,
    o0: usize,
    from: usize,
    to: usize,
    aligned: bool,
}

/// Geometry and pipeline shared by the blocks of one source dataset.
struct Layout {
    stages: Vec<Stage>,
    elem: usize,
    grid: Vec<Vec<hsize_t>>,
    c0: usize,
    row_bytes: usize,
}

/// Decodes the stored chunks a block needs and assembles and encodes its output chunks.
fn encode_block(
    layout: &Layout,
    jobs: &[Job],
    raw: &HashMap<(usize, usize), (Vec<u8>, u32)>,
    outputs: &[Arc<OwnedId>],
) -> RawResult<Vec<Batch>> {
    let (c0, row_bytes, grid) = (layout.c0, layout.row_bytes, &layout.grid);
    let mut rows: Vec<usize> = jobs.iter().filter(|j| !j.aligned).flat_map(|j| j.from / c0..=(j.to - 1) / c0).collect();
    rows.sort_unstable();
    rows.dedup();
    let keys: Vec<(usize, usize)> = rows.iter().flat_map(|r| (0..grid.len()).map(move |g| (*r, g))).collect();
    let decoded: HashMap<(usize, usize), Vec<u8>> = keys
        .par_iter()
        .map(|key| {
            let (bytes, mask) = &raw[key];
            decode(bytes, *mask, &layout.stages, layout.elem, c0 * row_bytes).map(|d| (*key, d))
        })
        .collect::<RawResult<_>>()?;
    let work: Vec<(&Job, usize)> = jobs.iter().flat_map(|job| (0..grid.len()).map(move |g| (job, g))).collect();
    let encoded: Vec<(usize, Vec<hsize_t>, Vec<u8>, u32)> = work
        .par_iter()
        .map(|&(job, g)| {
            let out_offset = offset((job.j * job.o0) as hsize_t, &grid[g]);
            if job.aligned {
                let (bytes, mask) = &raw[&(job.from / c0, g)];
                return Ok((job.target, out_offset, bytes.clone(), *mask));
            }
            let mut chunk = vec![0u8; job.o0 * row_bytes];
            for (t, src_row) in (job.from..job.to).enumerate() {
                let from = &decoded[&(src_row / c0, g)];
                let within = src_row % c0;
                chunk[t * row_bytes..(t + 1) * row_bytes]
                    .copy_from_slice(&from[within * row_bytes..(within + 1) * row_bytes]);
            }
            let (bytes, mask) = encode(chunk, &layout.stages, layout.elem)?;
            Ok((job.target, out_offset, bytes, mask))
        })
        .collect::<RawResult<_>>()?;
    let mut per_target: Vec<Vec<EncodedChunk>> = outputs.iter().map(|_| Vec::new()).collect();
    for (t, off, bytes, mask) in encoded {
        per_target[t].push((off, bytes, mask));
    }
    Ok(per_target
        .into_iter()
        .enumerate()
        .filter(|(_, c)| !c.is_empty())
        .map(|(t, chunks)| Batch { dataset: Arc::clone(&outputs[t]), chunks })
        .collect())
}

/// Copies row ranges of `src` (the segments of one demo, in order, not overlapping) into
/// freshly created datasets, chunk by chunk. The stored source chunks are read here, in
/// blocks; each block is decoded once for all the segments that need it (with h5py's
/// automatic chunking a chunk often holds more frames than a segment) and encoded and
/// written in the background by `writer`.
///
/// Returns false, having written nothing, when the dataset is not one this engine handles
/// (other filters, variable-length data, unallocated chunks); the caller then copies through
/// libhdf5.
pub fn copy_ranges_direct(src: &Dataset, targets: &[Target], writer: &ChunkWriter) -> RawResult<bool> {
    let Some(first) = targets.first() else { return Ok(true) };
    let Some(src_chunk) = &first.slice.src_chunk else { return Ok(false) };
    if first.slice.variable || targets.iter().any(|t| t.end <= t.start || t.slice.out_chunk.is_none()) {
        return Ok(false);
    }
    let Some(stages) = pipeline(src) else { return Ok(false) };
    if stages.is_empty() {
        return Ok(false);
    }
    // SAFETY: a size query on the datatype id the row slice keeps alive.
    let elem = unsafe { H5Tget_size(first.slice.dtype.0) };
    let grid = trailing_grid(&first.slice.dims, src_chunk);
    let row_bytes = src_chunk[1..].iter().product::<hsize_t>() as usize * elem;
    let c0 = src_chunk[0] as usize;

    // Every stored chunk the ranges need, with its size; an unallocated one means the fill
    // value, which only libhdf5 knows how to supply.
    let mut rows_needed: Vec<usize> = targets.iter().flat_map(|t| t.start / c0..=(t.end - 1) / c0).collect();
    rows_needed.dedup();
    let mut stored: HashMap<(usize, usize), u64> = HashMap::new();
    let all_allocated = hdf5::sync::sync(|| {
        for &r in &rows_needed {
            for (g, rest) in grid.iter().enumerate() {
                let off = offset((r * c0) as hsize_t, rest);
                let (mut mask, mut addr, mut size) = (0u32, 0 as haddr_t, 0 as hsize_t);
                let status =
                    // SAFETY: src is an open dataset, `off` has its rank, and the three out-pointers are live locals; under hdf5::sync.
                    unsafe { H5Dget_chunk_info_by_coord(src.id(), off.as_ptr(), &mut mask, &mut addr, &mut size) };
                if status < 0 || addr == HADDR_UNDEF {
                    return false;
                }
                stored.insert((r, g), size);
            }
        }
        true
    });
    if !all_allocated {
        return Ok(false);
    }

    let mut jobs = Vec::new();
    for (t, target) in targets.iter().enumerate() {
        let o0 = target.slice.out_chunk.as_ref().unwrap()[0] as usize;
        let rows = target.end - target.start;
        for j in 0..rows.div_ceil(o0) {
            let from = target.start + j * o0;
            let to = target.start + ((j + 1) * o0).min(rows);
            jobs.push(Job { target: t, j, o0, from, to, aligned: o0 == c0 && from % c0 == 0 && to - from == c0 });
        }
    }
    let outputs: Arc<Vec<Arc<OwnedId>>> = Arc::new(targets.iter().map(|t| Arc::clone(&t.slice.out)).collect());
    let layout = Arc::new(Layout { stages, elem, grid, c0, row_bytes });
    let job_bytes = |job: &Job| layout.grid.len() * (job.to - job.from) * row_bytes;
    let mut next = 0;
    while next < jobs.len() {
        let mut end = next;
        let mut bytes = 0;
        while end < jobs.len() && (end == next || bytes + job_bytes(&jobs[end]) <= BLOCK_BYTES) {
            bytes += job_bytes(&jobs[end]);
            end += 1;
        }
        let block: Vec<Job> = jobs[next..end].to_vec();
        next = end;
        let mut rows: Vec<usize> = block.iter().flat_map(|j| j.from / c0..=(j.to - 1) / c0).collect();
        rows.sort_unstable();
        rows.dedup();
        let raw: HashMap<(usize, usize), (Vec<u8>, u32)> = hdf5::sync::sync(|| {
            let mut raw = HashMap::new();
            for &r in &rows {
                for (g, rest) in layout.grid.iter().enumerate() {
                    let mut buf = vec![0u8; stored[&(r, g)] as usize];
                    let mut mask = 0u32;
                    let off = offset((r * c0) as hsize_t, rest);
                    // SAFETY: the buffer has the stored chunk's size as H5Dget_chunk_info_by_coord reported it, `off` has the dataset's rank; under hdf5::sync.
                    let status = unsafe {
                        H5Dread_chunk(src.id(), H5P_DEFAULT, off.as_ptr(), &mut mask, buf.as_mut_ptr() as *mut c_void)
                    };
                    if status < 0 {
                        return Err(RawError(format!("HDF5 could not read the stored chunk at {off:?}")));
                    }
                    raw.insert((r, g), (buf, mask));
                }
            }
            Ok(raw)
        })?;
        let (layout, outputs) = (Arc::clone(&layout), Arc::clone(&outputs));
        writer.spawn(move || encode_block(&layout, &block, &raw, &outputs));
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shuffle_round_trips_and_groups_bytes() {
        let data: Vec<u8> = (0..12).collect();
        let s = shuffle(&data, 4);
        assert_eq!(s, vec![0, 4, 8, 1, 5, 9, 2, 6, 10, 3, 7, 11]);
        assert_eq!(unshuffle(&s, 4), data);
    }

    #[test]
    fn encode_then_decode_gives_the_chunk_back() {
        let chunk: Vec<u8> = (0..4096u32).flat_map(|v| (v / 7).to_le_bytes()).collect();
        let stages = [Stage::Shuffle, Stage::Deflate(4)];
        let (bytes, mask) = encode(chunk.clone(), &stages, 4).unwrap();
        assert_eq!(mask, 0);
        assert!(bytes.len() < chunk.len() / 4);
        assert_eq!(decode(&bytes, mask, &stages, 4, chunk.len()).unwrap(), chunk);
        // Incompressible data is stored with deflate skipped, as libhdf5 does.
        let noise: Vec<u8> = (0..64u32).map(|v| (v.wrapping_mul(2654435761) >> 13) as u8).collect();
        let (stored, mask) = encode(noise.clone(), &[Stage::Deflate(9)], 1).unwrap();
        assert_eq!((stored, mask), (noise.clone(), 1));
        assert_eq!(decode(&noise, 1, &[Stage::Deflate(9)], 1, 64).unwrap(), noise);
    }

    #[test]
    fn the_trailing_grid_covers_partial_edge_chunks() {
        let grid = trailing_grid(&[10, 84, 84, 3], &[13, 21, 42, 2]);
        assert_eq!(grid.len(), 4 * 2 * 2);
        assert_eq!(grid[0], vec![0, 0, 0]);
        assert_eq!(grid.last().unwrap(), &vec![63, 42, 2]);
    }
}

#[cfg(test)]
mod engine_tests {
    use super::*;

    fn stored_chunk(ds: &Dataset, off: &[hsize_t]) -> Vec<u8> {
        // SAFETY: as in copy_ranges_direct: the buffer is sized from the chunk info, `off` has the dataset's rank.
        hdf5::sync::sync(|| unsafe {
            let (mut mask, mut addr, mut size) = (0u32, 0 as haddr_t, 0 as hsize_t);
            assert!(H5Dget_chunk_info_by_coord(ds.id(), off.as_ptr(), &mut mask, &mut addr, &mut size) >= 0);
            let mut buf = vec![0u8; size as usize];
            assert!(H5Dread_chunk(ds.id(), H5P_DEFAULT, off.as_ptr(), &mut mask, buf.as_mut_ptr() as *mut c_void) >= 0);
            buf
        })
    }

    #[test]
    fn cuts_shuffled_deflated_chunks_exactly_and_moves_aligned_ones_undecoded() {
        let dir = tempfile::tempdir().unwrap();
        let file = hdf5::File::create(dir.path().join("src.h5")).unwrap();
        let values: Vec<f32> = (0..30 * 5).map(|v| (v as f32).sin()).collect();
        let src = file.new_dataset::<f32>().shape((30, 5)).chunk((4, 3)).shuffle().deflate(6).create("x").unwrap();
        src.write_raw(&values).unwrap();
        for (start, end) in [(4usize, 24usize), (5, 23), (29, 30), (0, 30), (2, 3)] {
            let name = format!("cut_{start}_{end}");
            crate::rows::copy_rows(&src, &file, &name, start, end).unwrap();
            let out = file.dataset(&name).unwrap();
            let got: Vec<f32> = out.read_raw().unwrap();
            assert_eq!(got, values[start * 5..end * 5].to_vec(), "{name}");
            assert_eq!(out.filters(), src.filters(), "{name}");
            assert_eq!(out.chunk().unwrap(), vec![4.min(end - start), 3], "{name}");
        }
        // Start 4 lines up with the chunk grid: chunks come over as the stored bytes.
        let out = file.dataset("cut_4_24").unwrap();
        assert_eq!(stored_chunk(&out, &[0, 0]), stored_chunk(&src, &[4, 0]));
        assert_eq!(stored_chunk(&out, &[8, 3]), stored_chunk(&src, &[12, 3]));
        // The engine takes this pipeline; it declines one it does not implement.
        assert_eq!(pipeline(&src), Some(vec![Stage::Shuffle, Stage::Deflate(6)]));
        let checked = file.new_dataset::<f32>().shape((8, 5)).chunk((4, 5)).fletcher32().create("f").unwrap();
        assert_eq!(pipeline(&checked), None);
    }
}
