//! Output and input files of a run: parallel HDF5 field snapshots, the XDMF index ParaView
//! opens, the particle time series (CSV), the run summary (JSON) and atomic small-file writes.
//!
//! Every file that other tools read is written atomically: the data goes to
//! `<final name>.tmp-<tag>` in the same directory, is flushed to disk, and only then renamed
//! to its final name, so a crash never leaves a half-written file under the final name and a
//! previous file of the same name stays intact until the new one is complete.
//!
//! Units: everything written is SI (m, s, kg/m³, m/s); 2D forces and torques are per unit
//! depth (N/m and N·m/m).
//!
//! MPI: functions that take a communicator are collective (every rank of it calls them, in
//! the same order, with the same arguments unless a doc comment says otherwise). HDF5 calls are
//! serialised by one global lock inside the `hdf5` crate: call them from one thread per rank.
//! The other writers (`csv`, `summary`, `xdmf`, `atomic`) do no MPI and are meant for rank 0.

pub mod atomic;
pub mod checkpoint;
pub mod csv;
pub mod fields;
pub mod h5;
pub mod png;
pub mod rundir;
pub mod series;
pub mod summary;
pub mod vtkhdf;
pub mod xdmf;

use std::path::{Path, PathBuf};

pub use atomic::{check_writable_dir, write_atomic};
pub use csv::{ParticleCsv, ParticleRow, CSV_HEADER};
pub use fields::{
    field_file_name, write_fields, FieldOutput, FieldSnapshot, ParticlePolygons, SnapshotMeta,
};
pub use h5::{H5Reader, H5Scalar, H5Writer, TransferMode};
pub use rundir::{ClaimMode, RunDir};
pub use series::ParticleSeries;
pub use summary::{write_summary, IbmForcingSummary, RunSummary, StageSeconds};
pub use xdmf::XdmfSeries;

/// Errors of the `io` module. Every variant names the file or directory concerned, so the
/// binary can print it as a one-line reason.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The output directory cannot be created or written.
    #[error("output directory {path} is not writable: {reason}")]
    NotWritable {
        /// The directory.
        path: PathBuf,
        /// Why, in a few words (includes the operating system's message).
        reason: String,
    },
    /// The run may not take the output directory: another run holds it or left its outputs
    /// there, or it is a place that holds other files (`/`, an ancestor of the working
    /// directory).
    #[error("output directory {path} refused: {reason}")]
    DirRefused {
        /// The directory.
        path: PathBuf,
        /// Why, naming the holder or the files found.
        reason: String,
    },
    /// A file-system operation (create, write, fsync, rename, read) failed.
    #[error("{what} {path}: {source}")]
    Fs {
        /// The file or directory.
        path: PathBuf,
        /// What was being done, e.g. "cannot rename to".
        what: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// An HDF5 call failed.
    #[error("HDF5 error in {path}: {what}: {source}")]
    Hdf5 {
        /// The HDF5 file (the temporary name while it is being written).
        path: PathBuf,
        /// What was being done, e.g. "cannot write dataset rho".
        what: String,
        /// The HDF5 library's error (with its error stack message).
        #[source]
        source: hdf5::Error,
    },
    /// A caller passed inconsistent arguments (wrong slice length, rows outside the dataset,
    /// ranks disagreeing on a shape, ...). Nothing was written.
    #[error("invalid request for {path}: {what}")]
    Invalid {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// An existing file does not have the expected content (e.g. a CSV header that differs,
    /// a field file without the attributes this module writes).
    #[error("unexpected content in {path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// A file fails its verification (a checksum, a non-finite value, a missing part).
    #[error("{path} is corrupt: {what}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What failed.
        what: String,
    },
    /// A file the run needs (e.g. a checkpoint to restart from) does not exist.
    #[error("{path}: {what}")]
    NotFound {
        /// The file or directory searched.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
    /// JSON serialisation or parsing failed.
    #[error("JSON error in {path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// serde_json's error.
        #[source]
        source: serde_json::Error,
    },
    /// Another rank failed in a collective operation; this rank stopped too, so that no rank
    /// waits forever. The failing rank returns the real reason.
    #[error("{path}: rank {rank} failed in a collective operation ({what})")]
    OtherRank {
        /// The file concerned.
        path: PathBuf,
        /// The lowest failing rank.
        rank: i32,
        /// The operation.
        what: String,
    },
}

/// Result type of the `io` module.
pub type Result<T> = std::result::Result<T, IoError>;

impl IoError {
    pub(crate) fn fs(path: &Path, what: &str, source: std::io::Error) -> Self {
        IoError::Fs {
            path: path.to_path_buf(),
            what: what.to_string(),
            source,
        }
    }
    pub(crate) fn hdf5(path: &Path, what: impl Into<String>, source: hdf5::Error) -> Self {
        IoError::Hdf5 {
            path: path.to_path_buf(),
            what: what.into(),
            source,
        }
    }
    pub(crate) fn invalid(path: &Path, what: impl Into<String>) -> Self {
        IoError::Invalid {
            path: path.to_path_buf(),
            what: what.into(),
        }
    }
    pub(crate) fn format(path: &Path, what: impl Into<String>) -> Self {
        IoError::Format {
            path: path.to_path_buf(),
            what: what.into(),
        }
    }
}
