//! The file layer under the response log.
//!
//! [`ResponseLog`](crate::ResponseLog) does every file operation through a [`LogFs`], so that
//! what the disk does can be chosen in a test: [`StdFs`] is the real file system (the default),
//! [`FaultyFs`] wraps it and injects the faults a disk shows in the field — a full disk, an I/O
//! error, a short write, an fsync that fails (and loses the unsynced data, as Linux does), the
//! folder turning read-only, the clock jumping back. No root is needed to run it.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, SystemTime};

/// What identifies a file on disk (device and inode on Unix): two paths, or a path and an open
/// file, with equal identities are the same file.
pub type FileIdentity = (u64, u64);

/// The file operations the response log needs.
pub trait LogFs: std::fmt::Debug + Send + Sync {
    fn create_dir_all(&self, dir: &Path) -> io::Result<()>;
    /// Open for reading and writing, creating it if missing, never truncating.
    fn open_rw(&self, path: &Path) -> io::Result<Box<dyn LogFile>>;
    /// Open for appending, creating it if missing.
    fn open_append(&self, path: &Path) -> io::Result<Box<dyn LogFile>>;
    /// Open an existing file for writing at its start (not truncated).
    fn open_write(&self, path: &Path) -> io::Result<Box<dyn LogFile>>;
    /// Create (or truncate) a file for writing.
    fn create(&self, path: &Path) -> io::Result<Box<dyn LogFile>>;
    /// The whole content of a file.
    fn read(&self, path: &Path) -> io::Result<Vec<u8>>;
    /// Length of a file, `None` when it does not exist.
    fn len(&self, path: &Path) -> io::Result<Option<u64>>;
    /// The identity of the file at `path`, `None` when it does not exist (or the platform has
    /// no identities).
    fn identity(&self, path: &Path) -> io::Result<Option<FileIdentity>>;
    fn rename(&self, from: &Path, to: &Path) -> io::Result<()>;
    fn remove_file(&self, path: &Path) -> io::Result<()>;
    /// Make created and renamed entries of `dir` durable.
    fn sync_dir(&self, dir: &Path) -> io::Result<()>;
    /// The wall clock (for timestamps only: nothing is ordered by it).
    fn now(&self) -> SystemTime;
}

/// An open file of a [`LogFs`].
pub trait LogFile: std::fmt::Debug + Send {
    /// One `write(2)`: may write fewer bytes than given.
    fn write(&mut self, buf: &[u8]) -> io::Result<usize>;
    fn read_to_end(&mut self, buf: &mut Vec<u8>) -> io::Result<usize>;
    fn sync_data(&mut self) -> io::Result<()>;
    fn sync_all(&mut self) -> io::Result<()>;
    fn set_len(&mut self, len: u64) -> io::Result<()>;
    fn rewind(&mut self) -> io::Result<()>;
    /// Current length of the file.
    fn size(&self) -> io::Result<u64>;
    /// Take an exclusive advisory lock (`flock`) without waiting.
    fn try_lock(&self) -> Result<(), std::fs::TryLockError>;
    /// See [`LogFs::identity`].
    fn identity(&self) -> io::Result<Option<FileIdentity>>;

    /// Write all of `buf`, retrying short writes.
    fn write_all(&mut self, mut buf: &[u8]) -> io::Result<()> {
        while !buf.is_empty() {
            match self.write(buf) {
                Ok(0) => return Err(io::ErrorKind::WriteZero.into()),
                Ok(n) => buf = &buf[n..],
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

/// The real file system.
#[derive(Debug, Clone, Copy, Default)]
pub struct StdFs;

#[derive(Debug)]
struct StdFile(File);

#[cfg(unix)]
fn identity_of(meta: &std::fs::Metadata) -> Option<FileIdentity> {
    use std::os::unix::fs::MetadataExt;
    Some((meta.dev(), meta.ino()))
}

#[cfg(not(unix))]
fn identity_of(_meta: &std::fs::Metadata) -> Option<FileIdentity> {
    None
}

impl LogFile for StdFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf)
    }
    fn read_to_end(&mut self, buf: &mut Vec<u8>) -> io::Result<usize> {
        self.0.read_to_end(buf)
    }
    fn sync_data(&mut self) -> io::Result<()> {
        self.0.sync_data()
    }
    fn sync_all(&mut self) -> io::Result<()> {
        self.0.sync_all()
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        self.0.set_len(len)
    }
    fn rewind(&mut self) -> io::Result<()> {
        self.0.seek(SeekFrom::Start(0)).map(|_| ())
    }
    fn size(&self) -> io::Result<u64> {
        Ok(self.0.metadata()?.len())
    }
    fn try_lock(&self) -> Result<(), std::fs::TryLockError> {
        self.0.try_lock()
    }
    fn identity(&self) -> io::Result<Option<FileIdentity>> {
        Ok(identity_of(&self.0.metadata()?))
    }
}

fn boxed(file: File) -> Box<dyn LogFile> {
    Box::new(StdFile(file))
}

impl LogFs for StdFs {
    fn create_dir_all(&self, dir: &Path) -> io::Result<()> {
        std::fs::create_dir_all(dir)
    }
    fn open_rw(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(path)
            .map(boxed)
    }
    fn open_append(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map(boxed)
    }
    fn open_write(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        OpenOptions::new().write(true).open(path).map(boxed)
    }
    fn create(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        File::create(path).map(boxed)
    }
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        std::fs::read(path)
    }
    fn len(&self, path: &Path) -> io::Result<Option<u64>> {
        match std::fs::metadata(path) {
            Ok(meta) => Ok(Some(meta.len())),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }
    fn identity(&self, path: &Path) -> io::Result<Option<FileIdentity>> {
        match std::fs::metadata(path) {
            Ok(meta) => Ok(identity_of(&meta)),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }
    fn rename(&self, from: &Path, to: &Path) -> io::Result<()> {
        std::fs::rename(from, to)
    }
    fn remove_file(&self, path: &Path) -> io::Result<()> {
        std::fs::remove_file(path)
    }
    fn sync_dir(&self, dir: &Path) -> io::Result<()> {
        // Makes created and renamed entries durable (Linux, macOS); not possible on Windows.
        #[cfg(unix)]
        File::open(dir)?.sync_all()?;
        #[cfg(not(unix))]
        let _ = dir;
        Ok(())
    }
    fn now(&self) -> SystemTime {
        SystemTime::now()
    }
}

/// A fault that a [`FaultyFs`] injects into the next write (or sync) of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteFault {
    /// `ENOSPC`: nothing is written.
    NoSpace,
    /// `EIO`: nothing is written.
    Eio,
    /// A short write of this many bytes (returned as success), after which the disk is full:
    /// the next write fails with `ENOSPC`. Leaves part of the data on disk.
    ShortThenNoSpace(usize),
    /// A short write of this many bytes, after which the file system is remounted read-only
    /// (as ext4 does on an I/O error with `errors=remount-ro`): part of the data is on disk and
    /// cannot be taken back until the folder is writable again.
    ShortThenReadOnly(usize),
    /// A short write of this many bytes, after which writing goes on normally.
    Short(usize),
    /// The next `fsync` fails with `EIO` and the data written since the last successful sync is
    /// lost, as Linux does when writeback fails.
    SyncFails,
}

/// How the data folder turned read-only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadOnly {
    /// The file system was remounted read-only: every write fails with `EROFS`, also on files
    /// already open.
    Remount,
    /// The folder's permissions were removed: creating, renaming and opening for writing fail
    /// with `EACCES`; files already open can still be written.
    Permissions,
}

#[derive(Debug, Default)]
struct FaultState {
    /// Pending faults, each with the file-name suffix it applies to (`""`: any file).
    pending: Vec<(String, WriteFault)>,
    /// Files whose disk became full after a short write.
    full: bool,
    read_only: Option<ReadOnly>,
    clock_back: Duration,
    injected: usize,
}

/// A [`LogFs`] over the real file system that injects faults on request. Clones share their
/// faults.
#[derive(Debug, Clone, Default)]
pub struct FaultyFs {
    state: Arc<Mutex<FaultState>>,
}

fn injected(kind: io::ErrorKind, what: &str) -> io::Error {
    io::Error::new(kind, format!("{what} (injected fault)"))
}

fn no_space() -> io::Error {
    injected(io::ErrorKind::StorageFull, "No space left on device")
}

fn read_only_error(mode: ReadOnly) -> io::Error {
    match mode {
        ReadOnly::Remount => injected(io::ErrorKind::ReadOnlyFilesystem, "Read-only file system"),
        ReadOnly::Permissions => injected(io::ErrorKind::PermissionDenied, "Permission denied"),
    }
}

impl FaultyFs {
    pub fn new() -> FaultyFs {
        FaultyFs::default()
    }

    fn lock(&self) -> MutexGuard<'_, FaultState> {
        self.state
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Inject `fault` into the next write (or, for [`WriteFault::SyncFails`], sync) of a file
    /// whose name ends in `suffix` (e.g. `".csv"`; `""` for any file).
    pub fn fail_next(&self, suffix: &str, fault: WriteFault) {
        self.lock().pending.push((suffix.to_owned(), fault));
    }

    /// The disk is full (every write fails with `ENOSPC`) until [`FaultyFs::free_space`].
    pub fn fill_disk(&self) {
        self.lock().full = true;
    }

    pub fn free_space(&self) {
        self.lock().full = false;
    }

    /// Turn the folder read-only (`Some`) or writable again (`None`).
    pub fn set_read_only(&self, mode: Option<ReadOnly>) {
        self.lock().read_only = mode;
    }

    /// Set the wall clock this far behind the real one.
    pub fn set_clock_back(&self, by: Duration) {
        self.lock().clock_back = by;
    }

    /// How many faults were injected so far (a test checks that its fault was hit).
    pub fn injected(&self) -> usize {
        self.lock().injected
    }

    /// Error for an operation that creates, renames or opens for writing. `existing`: the
    /// operation opens this file, which a permission change on the folder does not stop if it
    /// exists.
    fn check_namespace(&self, existing: Option<&Path>) -> io::Result<()> {
        let mut state = self.lock();
        let refused = match state.read_only {
            Some(ReadOnly::Remount) => true,
            Some(ReadOnly::Permissions) => !existing.is_some_and(Path::exists),
            None => false,
        };
        if let Some(mode) = state.read_only.filter(|_| refused) {
            state.injected += 1;
            return Err(read_only_error(mode));
        }
        Ok(())
    }

    fn wrap(&self, path: &Path, file: File) -> io::Result<Box<dyn LogFile>> {
        let synced_len = file.metadata()?.len();
        Ok(Box::new(FaultyFile {
            fs: self.clone(),
            path: path.to_owned(),
            file,
            synced_len,
        }))
    }

    /// Take the first pending fault for `path` that `accept` accepts.
    fn take(&self, path: &Path, accept: impl Fn(WriteFault) -> bool) -> Option<WriteFault> {
        let name = path.to_string_lossy();
        let mut state = self.lock();
        let at = state
            .pending
            .iter()
            .position(|(suffix, f)| name.ends_with(suffix.as_str()) && accept(*f))?;
        state.injected += 1;
        Some(state.pending.remove(at).1)
    }
}

#[derive(Debug)]
struct FaultyFile {
    fs: FaultyFs,
    path: PathBuf,
    file: File,
    /// Length at the last successful sync: what a failed writeback falls back to.
    synced_len: u64,
}

impl FaultyFile {
    fn check_writable(&self) -> io::Result<()> {
        let mut state = self.fs.lock();
        if state.read_only == Some(ReadOnly::Remount) {
            state.injected += 1;
            return Err(read_only_error(ReadOnly::Remount));
        }
        if state.full {
            state.injected += 1;
            return Err(no_space());
        }
        Ok(())
    }

    fn sync(&mut self, all: bool) -> io::Result<()> {
        // A full disk does not stop a sync (of a truncation, say); a read-only one does.
        if self.fs.lock().read_only == Some(ReadOnly::Remount) {
            return Err(read_only_error(ReadOnly::Remount));
        }
        if self
            .fs
            .take(&self.path, |f| f == WriteFault::SyncFails)
            .is_some()
        {
            // Writeback failed: the dirty pages are dropped, the file falls back to what the
            // last successful sync made durable.
            self.file.set_len(self.synced_len)?;
            return Err(injected(io::ErrorKind::Other, "Input/output error"));
        }
        if all {
            self.file.sync_all()?;
        } else {
            self.file.sync_data()?;
        }
        self.synced_len = self.file.metadata()?.len();
        Ok(())
    }
}

impl LogFile for FaultyFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.check_writable()?;
        match self.fs.take(&self.path, |f| f != WriteFault::SyncFails) {
            None | Some(WriteFault::SyncFails) => self.file.write(buf),
            Some(WriteFault::NoSpace) => Err(no_space()),
            Some(WriteFault::Eio) => Err(injected(io::ErrorKind::Other, "Input/output error")),
            Some(WriteFault::ShortThenNoSpace(n)) => {
                let written = self.file.write(&buf[..n.min(buf.len())])?;
                self.fs.lock().full = true;
                Ok(written)
            }
            Some(WriteFault::ShortThenReadOnly(n)) => {
                let written = self.file.write(&buf[..n.min(buf.len())])?;
                self.fs.lock().read_only = Some(ReadOnly::Remount);
                Ok(written)
            }
            Some(WriteFault::Short(n)) => self.file.write(&buf[..n.clamp(1, buf.len().max(1))]),
        }
    }
    fn read_to_end(&mut self, buf: &mut Vec<u8>) -> io::Result<usize> {
        self.file.read_to_end(buf)
    }
    fn sync_data(&mut self) -> io::Result<()> {
        self.sync(false)
    }
    fn sync_all(&mut self) -> io::Result<()> {
        self.sync(true)
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        {
            let mut state = self.fs.lock();
            if state.read_only == Some(ReadOnly::Remount) {
                state.injected += 1;
                return Err(read_only_error(ReadOnly::Remount));
            }
        }
        self.file.set_len(len)?;
        self.synced_len = self.synced_len.min(len);
        Ok(())
    }
    fn rewind(&mut self) -> io::Result<()> {
        self.file.seek(SeekFrom::Start(0)).map(|_| ())
    }
    fn size(&self) -> io::Result<u64> {
        Ok(self.file.metadata()?.len())
    }
    fn try_lock(&self) -> Result<(), std::fs::TryLockError> {
        self.file.try_lock()
    }
    fn identity(&self) -> io::Result<Option<FileIdentity>> {
        Ok(identity_of(&self.file.metadata()?))
    }
}

impl LogFs for FaultyFs {
    fn create_dir_all(&self, dir: &Path) -> io::Result<()> {
        if !dir.is_dir() {
            self.check_namespace(None)?;
        }
        std::fs::create_dir_all(dir)
    }
    fn open_rw(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        self.check_namespace(Some(path))?;
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(path)?;
        self.wrap(path, file)
    }
    fn open_append(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        self.check_namespace(Some(path))?;
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        self.wrap(path, file)
    }
    fn open_write(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        self.check_namespace(Some(path))?;
        let file = OpenOptions::new().write(true).open(path)?;
        self.wrap(path, file)
    }
    fn create(&self, path: &Path) -> io::Result<Box<dyn LogFile>> {
        self.check_namespace(None)?;
        let file = File::create(path)?;
        self.wrap(path, file)
    }
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        StdFs.read(path)
    }
    fn len(&self, path: &Path) -> io::Result<Option<u64>> {
        StdFs.len(path)
    }
    fn identity(&self, path: &Path) -> io::Result<Option<FileIdentity>> {
        StdFs.identity(path)
    }
    fn rename(&self, from: &Path, to: &Path) -> io::Result<()> {
        self.check_namespace(None)?;
        std::fs::rename(from, to)
    }
    fn remove_file(&self, path: &Path) -> io::Result<()> {
        self.check_namespace(None)?;
        std::fs::remove_file(path)
    }
    fn sync_dir(&self, dir: &Path) -> io::Result<()> {
        StdFs.sync_dir(dir)
    }
    fn now(&self) -> SystemTime {
        let back = self.lock().clock_back;
        SystemTime::now()
            .checked_sub(back)
            .unwrap_or(SystemTime::UNIX_EPOCH)
    }
}
