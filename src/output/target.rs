//! Where the output goes, and how it gets there without losing anything.
//!
//! The path is checked before the lattice is built. The file is written under a temporary
//! name in the same folder and published under its final name once its first frame is on
//! disk: without `--force` by a hard link, which fails if the name exists (two runs on one
//! output cannot both win); with `--force` by a rename, which replaces the old file
//! atomically, and only if it is a regular file mdca wrote. A run that fails before its
//! first frame leaves the folder as it was. A small reserve of disk space, held by an
//! unlinked file, is given back when the disk fills up so that the writer can still record
//! the status and close a readable file. The temporary name carries the host and process,
//! so that a later run on the same output removes what a run killed before its first frame
//! left, once that process is gone (`remove_stale_partials`).

use std::ffi::OsString;
use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Bytes of disk space held back for closing the file cleanly on a full disk.
pub const RESERVE_BYTES: usize = 256 << 10;

/// The HDF5 superblock signature (at offset 0 for the files mdca writes).
const HDF5_SIGNATURE: [u8; 8] = *b"\x89HDF\r\n\x1a\n";

/// Why an output path cannot be used. `Bad` messages are said of the path ("is a folder").
#[derive(Debug)]
pub enum PathError {
    /// The path itself is unusable (a folder, a device, a NUL, a missing folder...): bad input.
    Bad(String),
    /// The file exists and may not be replaced: bad input, the message names --force.
    Exists(String),
    /// The environment failed (no space, I/O error): a failure of the run.
    Io(String),
}

impl PathError {
    pub fn message(&self) -> &str {
        match self {
            PathError::Bad(m) | PathError::Exists(m) | PathError::Io(m) => m,
        }
    }
}

/// A disk-full or quota error.
pub fn is_no_space(e: &io::Error) -> bool {
    // ENOSPC and EDQUOT on Linux.
    e.kind() == io::ErrorKind::StorageFull
        || e.kind() == io::ErrorKind::QuotaExceeded
        || matches!(e.raw_os_error(), Some(28 | 122))
}

/// Checks that need no file system: a NUL, an empty name, a name that is a folder.
pub fn check_name(path: &Path) -> Result<(), String> {
    let bytes = path.as_os_str().as_encoded_bytes();
    if bytes.is_empty() {
        return Err("the output file name is empty".into());
    }
    if bytes.contains(&0) {
        return Err("the output file name contains a NUL character".into());
    }
    if bytes.ends_with(b"/") || path.file_name().is_none() {
        return Err("names a folder; give the name of the output file".into());
    }
    Ok(())
}

fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A sibling of `path` named `.<name>.<suffix>`.
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut name = OsString::from(".");
    name.push(path.file_name().unwrap_or_default());
    name.push(format!(".{suffix}"));
    folder_of(path).join(name)
}

/// The temporary name's suffix for process `pid` of this host: "partial-<host>-<pid>".
fn partial_suffix(pid: u32) -> String {
    format!("{}{pid}", partial_of_host())
}

/// "partial-<host>-": the start of the suffixes of this host's processes.
fn partial_of_host() -> String {
    format!("partial-{}-", host_tag())
}

/// The host name with every character but letters, digits, `.` and `_` as `_`.
fn host_tag() -> String {
    crate::provenance::host_name()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Remove the temporary files of `path` that runs on this host left when they were killed
/// before their first frame (SIGKILL, a node's out-of-memory killer): regular files named
/// for a process of this host that no longer runs, which no process holds a lock on (HDF5
/// locks the files it has open; this guards against another PID namespace). Nothing is
/// removed where /proc cannot tell which processes run. Returns the removed files.
pub fn remove_stale_partials(path: &Path) -> Vec<PathBuf> {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return Vec::new();
    }
    let mut prefix = OsString::from(".");
    prefix.push(path.file_name().unwrap_or_default());
    let Some(prefix) = prefix
        .to_str()
        .map(|p| format!("{p}.{}", partial_of_host()))
    else {
        return Vec::new();
    };
    let Ok(entries) = fs::read_dir(folder_of(path)) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(prefix.as_str()))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let file = entry.path();
        let regular = file
            .symlink_metadata()
            .is_ok_and(|m| m.file_type().is_file());
        if !regular || pid == std::process::id() || proc.join(pid.to_string()).exists() {
            continue;
        }
        let unlocked = File::open(&file).is_ok_and(|f| f.try_lock().is_ok());
        if unlocked && fs::remove_file(&file).is_ok() {
            removed.push(file);
        }
    }
    removed.sort();
    removed
}

/// Whether `--force` may replace this regular file: an empty file, or an HDF5 file whose
/// `/h5md/creator@name` is "mdca".
fn replaceable(path: &Path) -> Result<(), PathError> {
    let refuse = |why: &str| {
        PathError::Bad(format!(
            "{why}; --force replaces only an output file of mdca (remove it yourself if it may go)"
        ))
    };
    let mut head = [0u8; 8];
    let mut f = File::open(path).map_err(|e| PathError::Bad(format!("cannot be read: {e}")))?;
    let n = io::Read::read(&mut f, &mut head)
        .map_err(|e| PathError::Bad(format!("cannot be read: {e}")))?;
    if n == 0 {
        return Ok(());
    }
    if n < 8 || head != HDF5_SIGNATURE {
        return Err(refuse("is not an HDF5 file"));
    }
    drop(f);
    hdf5::silence_errors(true);
    let h5 = hdf5::File::open(path)
        .map_err(|_| refuse("cannot be opened as HDF5 (damaged, or open in another run)"))?;
    let creator = h5
        .group("h5md/creator")
        .and_then(|g| g.attr("name"))
        .and_then(|a| super::h5md::read_text_attr(&a));
    match creator {
        Ok(name) if name == "mdca" => Ok(()),
        _ => Err(refuse(
            "was not written by mdca (no /h5md/creator@name = \"mdca\")",
        )),
    }
}

/// Whether the final name may receive the new file.
fn check_final(path: &Path, force: bool) -> Result<(), PathError> {
    let meta = match fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(PathError::Bad(e.to_string())),
    };
    let kind = meta.file_type();
    if kind.is_symlink() {
        return Err(PathError::Bad(match fs::metadata(path) {
            Err(_) => "is a dangling symbolic link; remove it or give another name".into(),
            Ok(_) => "is a symbolic link; mdca does not write through links (give the path of its target or another name)".into(),
        }));
    }
    if kind.is_dir() {
        return Err(PathError::Bad(
            "is a folder; give the name of the output file".into(),
        ));
    }
    if !kind.is_file() {
        return Err(PathError::Bad(
            "is not a regular file (a device, FIFO or socket); mdca writes only regular files"
                .into(),
        ));
    }
    if !force {
        return Err(PathError::Exists(format!(
            "{}: the output file exists; use --force to overwrite it",
            path.display()
        )));
    }
    replaceable(path)
}

/// Fill `f` with `n` bytes that no file system compresses or deduplicates away.
fn fill(f: &mut File, n: usize) -> io::Result<()> {
    let mut x = 0x9E37_79B9_7F4A_7C15u64 ^ u64::from(std::process::id());
    let mut buf = vec![0u8; 64 << 10];
    let mut left = n;
    while left > 0 {
        for w in buf.chunks_exact_mut(8) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            w.copy_from_slice(&x.to_le_bytes());
        }
        let k = left.min(buf.len());
        f.write_all(&buf[..k])?;
        left -= k;
    }
    f.sync_data()
}

/// The output file of a run: its final name, the temporary name it is written under until
/// published, and the disk space held in reserve.
#[derive(Debug)]
pub struct Target {
    path: PathBuf,
    temp: PathBuf,
    force: bool,
    published: bool,
    reserve: Option<File>,
}

impl Target {
    /// Check the output path and reserve a temporary file next to it (nothing is left
    /// behind if the run stops before publishing).
    pub fn prepare(path: &Path, force: bool) -> Result<Target, PathError> {
        check_name(path).map_err(PathError::Bad)?;
        let folder = folder_of(path);
        match fs::metadata(folder) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => {
                return Err(PathError::Bad(format!(
                    "`{}` is not a folder",
                    folder.display()
                )));
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(PathError::Bad(format!(
                    "the folder `{}` of the output file does not exist",
                    folder.display()
                )));
            }
            Err(e) => {
                return Err(PathError::Bad(format!("`{}`: {e}", folder.display())));
            }
        }
        check_final(path, force)?;
        let temp = sibling(path, &partial_suffix(std::process::id()));
        let created = File::options().write(true).create_new(true).open(&temp);
        if let Err(e) = created {
            let m = format!("cannot create a file in `{}`: {e}", folder.display());
            return Err(if is_no_space(&e) {
                PathError::Io(format!(
                    "no space left on device writing {p} at step 0; {p} is left as it was",
                    p = path.display()
                ))
            } else {
                PathError::Bad(m)
            });
        }
        let mut target = Target {
            path: path.to_path_buf(),
            temp,
            force,
            published: false,
            reserve: None,
        };
        target.reserve = Some(target.hold_reserve()?);
        Ok(target)
    }

    /// The file of a run being resumed: it exists under its final name already.
    pub fn existing(path: &Path) -> Result<Target, PathError> {
        let mut target = Target {
            path: path.to_path_buf(),
            temp: path.to_path_buf(),
            force: false,
            published: true,
            reserve: None,
        };
        target.reserve = Some(target.hold_reserve()?);
        Ok(target)
    }

    /// An unlinked file holding RESERVE_BYTES: the space comes back when it is closed, also
    /// when the process is killed.
    fn hold_reserve(&self) -> Result<File, PathError> {
        let name = sibling(&self.path, &format!("reserve-{}", std::process::id()));
        let io_err = |e: io::Error| {
            if is_no_space(&e) {
                PathError::Io(format!(
                    "no space left on device writing {p} at step 0; {p} is left as it was",
                    p = self.path.display()
                ))
            } else {
                PathError::Io(format!("{}: {e}", name.display()))
            }
        };
        let mut f = File::options()
            .write(true)
            .create_new(true)
            .open(&name)
            .map_err(io_err)?;
        let _ = fs::remove_file(&name);
        fill(&mut f, RESERVE_BYTES).map_err(io_err)?;
        Ok(f)
    }

    /// The final name.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The name the file is written under until it is published.
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    pub fn is_published(&self) -> bool {
        self.published
    }

    /// Give the reserved disk space back (on a full disk, before closing the file).
    pub fn release_reserve(&mut self) {
        self.reserve = None;
    }

    /// Make the file visible under its final name.
    pub fn publish(&mut self) -> Result<(), PathError> {
        if self.published {
            return Ok(());
        }
        check_final(&self.path, self.force)?;
        if self.force {
            fs::rename(&self.temp, &self.path).map_err(|e| self.publish_error(e))?;
        } else {
            match fs::hard_link(&self.temp, &self.path) {
                Ok(()) => {
                    let _ = fs::remove_file(&self.temp);
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                    return Err(self.exists());
                }
                // No hard links here (some network or FAT file systems): reserve the name
                // with an exclusive create, then rename over the placeholder.
                Err(_) => {
                    match File::options()
                        .write(true)
                        .create_new(true)
                        .open(&self.path)
                    {
                        Ok(_) => {}
                        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                            return Err(self.exists());
                        }
                        Err(e) => return Err(self.publish_error(e)),
                    }
                    fs::rename(&self.temp, &self.path).map_err(|e| self.publish_error(e))?;
                }
            }
        }
        self.published = true;
        Ok(())
    }

    fn exists(&self) -> PathError {
        PathError::Exists(format!(
            "{}: the output file was created by another process during the run; use --force to overwrite it",
            self.path.display()
        ))
    }

    fn publish_error(&self, e: io::Error) -> PathError {
        PathError::Io(format!(
            "{}: cannot move the new file to this name: {e}",
            self.path.display()
        ))
    }
}

impl Drop for Target {
    fn drop(&mut self) {
        if !self.published {
            let _ = fs::remove_file(&self.temp);
        }
    }
}
