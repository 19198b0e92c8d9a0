//! Parallel HDF5 over MPI-IO (feature `mpi`): one file opened by every rank, and the frames of
//! a per-automaton series written by every rank for the automata it owns. A decomposed run's
//! output file is written this way (`h5md::Collective`). Every rank makes the same metadata
//! calls (open, resize, flush) and writes only its own rows. Filtered (compressed) datasets need collective transfers; unfiltered ones
//! take either. `examples/mpio_frames.rs` writes uncompressed frames with independent transfers
//! and compressed ones with collective transfers, from 1 to 4 ranks, and the bytes agree.

use hdf5::file::FileCloseDegree;
use hdf5::{Dataset, File};
use hdf5_sys::h5d::{H5Dget_space, H5Dwrite};
use hdf5_sys::h5i::hid_t;
use hdf5_sys::h5p::{
    H5FD_mpio_xfer_t, H5P_CLS_DATASET_XFER, H5Pclose, H5Pcreate, H5Pset_dxpl_mpio,
};
use hdf5_sys::h5s::{
    H5S_seloper_t, H5Sclose, H5Screate_simple, H5Sget_simple_extent_dims, H5Sselect_hyperslab,
    H5Sselect_none,
};
use mpi::raw::AsRaw;
use mpi::topology::SimpleCommunicator;
use std::path::Path;

/// How a write moves its data: each rank alone, or all ranks together (needed by filters).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transfer {
    Independent,
    Collective,
}

/// Create `path` (truncating it) as one file of every rank of `comm`; every rank calls it.
/// The close degree is strong: a group in which a dataset was created keeps one reference
/// after its handle is dropped (hdf5-metno 0.15), and MPI-IO's default degree (semi) then
/// refuses to close the file.
pub fn create(path: &Path, comm: &SimpleCommunicator) -> hdf5::Result<File> {
    shared(comm).create(path)
}

/// Open an existing file read-write as one file of every rank of `comm` (strong close degree,
/// as `create`); every rank calls it.
pub fn open(path: &Path, comm: &SimpleCommunicator) -> hdf5::Result<File> {
    shared(comm).open_rw(path)
}

/// The file access of `create` and `open`: the MPI-IO driver over `comm`, strong close degree.
fn shared(comm: &SimpleCommunicator) -> hdf5::file::FileBuilder {
    let mut builder = File::with_options();
    builder.with_fapl(|p| {
        p.mpio(comm.as_raw(), None)
            .fclose_degree(FileCloseDegree::Strong)
    });
    builder
}

/// Values in memory, in the type of the dataset (no conversion on the way to the file).
#[derive(Clone, Copy, Debug)]
pub enum Values<'a> {
    F64(&'a [f64]),
    F32(&'a [f32]),
}

impl Values<'_> {
    fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
        }
    }
}

/// Close a file opened through MPI-IO, and everything still open in it; every rank calls it.
pub fn close(file: File) -> hdf5::Result<()> {
    file.close()
}

/// The runs of consecutive values of an ascending list: (first, length).
pub fn runs(sorted: &[u32]) -> Vec<(u64, u64)> {
    let mut out: Vec<(u64, u64)> = Vec::new();
    for &i in sorted {
        match out.last_mut() {
            Some((first, len)) if *first + *len == u64::from(i) => *len += 1,
            _ => out.push((u64::from(i), 1)),
        }
    }
    out
}

/// Write `values` into frame `frame` of `ds` (shape [T, N, width], T > frame): the rows of the
/// automata `rows` (global indices, ascending), `width` values each, in the order of `rows`.
/// Every rank calls it with its own rows (none is allowed) and the same `transfer`.
pub fn write_rows(
    ds: &Dataset,
    frame: usize,
    rows: &[u32],
    values: &[f64],
    transfer: Transfer,
) -> hdf5::Result<()> {
    write_samples(ds, frame..frame + 1, rows, Values::F64(values), transfer)
}

/// Write the samples `frames` of `ds` (shape [T, N, width], T ≥ frames.end) for the rows
/// `rows` (ascending): `values` sample-major, then in the order of `rows`, `width` each.
/// Every rank calls it with its own rows (none is allowed) and the same `transfer`.
pub fn write_samples(
    ds: &Dataset,
    frames: std::ops::Range<usize>,
    rows: &[u32],
    values: Values,
    transfer: Transfer,
) -> hdf5::Result<()> {
    hdf5::sync::sync(|| unsafe {
        let file_space = H5Dget_space(ds.id());
        if file_space < 0 {
            return Err(failed("H5Dget_space"));
        }
        let mut dims = [0u64; 3];
        let rank = H5Sget_simple_extent_dims(file_space, dims.as_mut_ptr(), std::ptr::null_mut());
        let width = dims[2] as usize;
        let k = frames.len();
        let shape_ok =
            rank == 3 && (frames.end as u64) <= dims[0] && values.len() == k * rows.len() * width;
        let result = if !shape_ok {
            Err(format!(
                "MPI-IO write: {} values for {} rows of samples {frames:?} of a dataset {dims:?}",
                values.len(),
                rows.len()
            )
            .into())
        } else {
            select_and_write(ds.id(), file_space, frames, rows, width, values, transfer)
        };
        H5Sclose(file_space);
        result
    })
}

fn failed(what: &str) -> hdf5::Error {
    format!("MPI-IO write: {what} failed").into()
}

/// The body of `write_rows` (inside the library lock).
unsafe fn select_and_write(
    dataset: hid_t,
    file_space: hid_t,
    frames: std::ops::Range<usize>,
    rows: &[u32],
    width: usize,
    values: Values,
    transfer: Transfer,
) -> hdf5::Result<()> {
    let count = values.len().max(1) as u64;
    let mem_space = unsafe { H5Screate_simple(1, &count, std::ptr::null()) };
    let dxpl = unsafe { H5Pcreate(*H5P_CLS_DATASET_XFER) };
    let mode = match transfer {
        Transfer::Independent => H5FD_mpio_xfer_t::H5FD_MPIO_INDEPENDENT,
        Transfer::Collective => H5FD_mpio_xfer_t::H5FD_MPIO_COLLECTIVE,
    };
    let mut status = if mem_space < 0 || dxpl < 0 || unsafe { H5Pset_dxpl_mpio(dxpl, mode) } < 0 {
        Err(failed("a property or space"))
    } else {
        Ok(())
    };
    if status.is_ok() {
        if rows.is_empty() || frames.is_empty() {
            unsafe {
                H5Sselect_none(file_space);
                H5Sselect_none(mem_space);
            }
        } else {
            let mut op = H5S_seloper_t::H5S_SELECT_SET;
            for (first, len) in runs(rows) {
                let start = [frames.start as u64, first, 0];
                let block = [frames.len() as u64, len, width as u64];
                let selected = unsafe {
                    H5Sselect_hyperslab(
                        file_space,
                        op,
                        start.as_ptr(),
                        std::ptr::null(),
                        block.as_ptr(),
                        std::ptr::null(),
                    )
                };
                if selected < 0 {
                    status = Err(failed("H5Sselect_hyperslab"));
                    break;
                }
                op = H5S_seloper_t::H5S_SELECT_OR;
            }
        }
    }
    if status.is_ok() {
        let (native, data) = match values {
            Values::F64(v) => (*hdf5_sys::h5t::H5T_NATIVE_DOUBLE, v.as_ptr().cast()),
            Values::F32(v) => (*hdf5_sys::h5t::H5T_NATIVE_FLOAT, v.as_ptr().cast()),
        };
        let written = unsafe { H5Dwrite(dataset, native, mem_space, file_space, dxpl, data) };
        if written < 0 {
            status = Err(failed("H5Dwrite"));
        }
    }
    unsafe {
        if dxpl >= 0 {
            H5Pclose(dxpl);
        }
        if mem_space >= 0 {
            H5Sclose(mem_space);
        }
    }
    status
}
