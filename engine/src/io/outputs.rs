//! The outputs of one command as one commit. Every output path is checked before any work (its
//! folder exists, it is not a directory, not one of the command's inputs, not named twice, and a
//! file can be created beside it), each file is written to a temporary beside its target, and
//! `commit` renames them all at the end: a command that fails leaves every earlier output as it
//! was. Special files are honoured: a symlink is followed to its target, a character device or a
//! FIFO is written through (`--out /dev/null` stays a device), a replaced regular file keeps its
//! mode. Temporaries left by killed runs are removed when a later run writes into the same folder.
use crate::{Error, Result};
use std::collections::HashSet;
use std::fs::{File, Permissions};
use std::path::{Path, PathBuf};

/// How a target is written at commit.
#[derive(Clone, Debug)]
enum Kind {
    /// A new file: the temporary is renamed onto it.
    New,
    /// An existing regular file: renamed over, with the old file's mode.
    Replace(Permissions),
    /// A character device, block device or FIFO: the bytes are copied into it.
    WriteThrough,
}

#[derive(Debug)]
struct Output {
    /// The path as the user gave it (for messages).
    shown: PathBuf,
    /// Where the bytes go: `shown` with its symlinks followed.
    target: PathBuf,
    tmp: PathBuf,
    kind: Kind,
    written: bool,
}

/// A folder this command owns files in; `own` are the command's names (one `*` each, optionally
/// under one subfolder: `frame_*.png`, `frames/*.png`), removed at commit when this run did not
/// write them (so a rerun leaves no stale frames).
#[derive(Debug)]
struct Folder {
    dir: PathBuf,
    own: Vec<&'static str>,
}

/// The output files of one command (see the module's comment).
#[derive(Debug, Default)]
pub struct Outputs {
    /// Inputs: canonical path and, on Unix, (device, inode).
    inputs: Vec<(PathBuf, PathBuf, Option<(u64, u64)>)>,
    outputs: Vec<Output>,
    /// Index of each output by its given path and by its canonical target.
    by_shown: std::collections::HashMap<PathBuf, usize>,
    by_canon: std::collections::HashMap<PathBuf, usize>,
    folders: Vec<Folder>,
    /// Folders this command created (removed again, when empty, if it fails).
    created: Vec<PathBuf>,
    /// Folders whose stale temporaries have been looked for.
    cleaned: HashSet<PathBuf>,
    committed: bool,
}

fn shown(p: &Path) -> String {
    p.display().to_string()
}

/// `p` with symlinks followed (up to 40, as the kernel); a dangling link gives its target.
fn follow(p: &Path) -> Result<PathBuf> {
    let mut p = p.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = std::fs::read_link(&p).map_err(|e| Error::file(shown(&p), e))?;
                p = match p.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(Error::file(shown(&p), "too many levels of symbolic links"))
}

fn parent_of(p: &Path) -> &Path {
    p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// An absolute, normalised name for `p` whose folder exists (the file itself need not).
fn canonical(p: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(p) {
        return c;
    }
    match (std::fs::canonicalize(parent_of(p)), p.file_name()) {
        (Ok(d), Some(n)) => d.join(n),
        _ => p.to_path_buf(),
    }
}

#[cfg(unix)]
fn identity(p: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
}
#[cfg(not(unix))]
fn identity(_: &Path) -> Option<(u64, u64)> {
    None
}

#[cfg(unix)]
fn is_special(t: &std::fs::FileType) -> bool {
    use std::os::unix::fs::FileTypeExt;
    t.is_char_device() || t.is_block_device() || t.is_fifo()
}
#[cfg(not(unix))]
fn is_special(_: &std::fs::FileType) -> bool {
    false
}

/// Whether process `pid` still runs (Linux: `/proc`); unknown (no `/proc`) counts as running, so
/// nothing is removed where it cannot be told.
fn pid_alive(pid: u32) -> bool {
    !Path::new("/proc/self").exists() || Path::new("/proc").join(pid.to_string()).exists()
}

/// The process that left a temporary named `.NAME.tmpPID` or `.NAME.partial-PID`.
pub fn temporary_owner(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (_, pid) = rest.rsplit_once(".tmp").or_else(|| rest.rsplit_once(".partial-"))?;
    (!pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())).then(|| pid.parse().ok()).flatten()
}

/// Removes the temporaries of dead runs in `dir` (files `.NAME.tmpPID`, folders
/// `.NAME.partial-PID`); what cannot be removed is left.
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(temporary_owner) else {
            continue;
        };
        if pid == std::process::id() || pid_alive(pid) {
            continue;
        }
        let p = e.path();
        let _ = match e.file_type() {
            Ok(t) if t.is_dir() => std::fs::remove_dir_all(&p),
            Ok(t) if t.is_file() => std::fs::remove_file(&p),
            _ => Ok(()),
        };
    }
}

/// Whether `name` (relative to its folder, `/`-separated) matches `pattern` (one `*`).
fn glob_match(pattern: &str, name: &str) -> bool {
    match pattern.split_once('*') {
        Some((pre, post)) => name.len() >= pre.len() + post.len() && name.starts_with(pre) && name.ends_with(post) && !name[pre.len()..name.len() - post.len()].contains('/'),
        None => pattern == name,
    }
}

impl Outputs {
    pub fn new() -> Outputs {
        Outputs::default()
    }

    /// Checks `outputs` as `file` does, against `inputs`, and writes nothing: for commands that
    /// write their outputs one at a time later (training checkpoints), so that a bad path is
    /// reported before the work and not after it.
    pub fn check(inputs: &[&Path], outputs: &[&Path]) -> Result<()> {
        let mut o = Outputs::new();
        for p in inputs {
            o.input(p);
        }
        for p in outputs {
            o.file(p)?;
        }
        Ok(())
    }

    /// Records an input, so that no output may be it.
    pub fn input(&mut self, p: &Path) -> &mut Self {
        self.inputs.push((p.to_path_buf(), canonical(p), identity(p)));
        self
    }

    fn same_as_input(&self, target: &Path) -> Option<&Path> {
        let (c, id) = (canonical(target), identity(target));
        self.inputs.iter().find(|(_, ic, iid)| *ic == c || (id.is_some() && *iid == id)).map(|(s, _, _)| s.as_path())
    }

    fn check_folder_name(&self, dir: &Path, user: &Path) -> Result<()> {
        match std::fs::metadata(dir) {
            Ok(m) if m.is_dir() => Ok(()),
            Ok(_) => Err(Error::file(shown(user), format!("{} is not a folder", shown(dir)))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(Error::file(shown(user), format!("folder {} does not exist", shown(dir)))),
            Err(e) => Err(Error::file(shown(user), format!("folder {}: {e}", shown(dir)))),
        }
    }

    /// Declares an output file: checked now, written with `write`, in place at `commit`.
    pub fn file(&mut self, p: &Path) -> Result<()> {
        if p.file_name().is_none() {
            return Err(Error::file(shown(p), "expected a file path"));
        }
        let target = follow(p)?;
        let kind = match std::fs::metadata(&target) {
            Ok(m) if m.is_dir() => return Err(Error::file(shown(p), "is a directory; expected a file path")),
            Ok(m) if is_special(&m.file_type()) => Kind::WriteThrough,
            Ok(m) => Kind::Replace(m.permissions()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Kind::New,
            Err(e) => return Err(Error::file(shown(p), e)),
        };
        let dir = parent_of(&target).to_path_buf();
        if !self.folders.iter().any(|f| dir.starts_with(&f.dir)) {
            self.check_folder_name(&dir, p)?;
        }
        if !matches!(kind, Kind::WriteThrough) {
            if let Some(input) = self.same_as_input(&target) {
                return Err(Error::file(shown(p), format!("is also an input ({}); write to another path", shown(input))));
            }
        }
        let canon = canonical(&target);
        if let Some(&i) = self.by_canon.get(&canon) {
            return Err(Error::file(shown(p), format!("is also the output {}; give each output its own path", shown(&self.outputs[i].shown))));
        }
        let name = target.file_name().unwrap_or_default().to_string_lossy().into_owned();
        let tmp = if matches!(kind, Kind::WriteThrough) {
            // A device's folder is not ours to write in: the bytes wait in the temporary folder.
            std::env::temp_dir().join(format!(".persona-{}-{name}.tmp{}", self.outputs.len(), std::process::id()))
        } else {
            self.make_folder(&dir, p)?;
            dir.join(format!(".{name}.tmp{}", std::process::id()))
        };
        // Reserving the temporary now shows that the folder is writable before any work.
        File::create(&tmp).map_err(|e| Error::file(shown(p), format!("cannot create a file in {} ({e})", shown(&dir))))?;
        self.by_shown.insert(p.to_path_buf(), self.outputs.len());
        self.by_canon.insert(canon, self.outputs.len());
        self.outputs.push(Output { shown: p.to_path_buf(), target, tmp, kind, written: false });
        Ok(())
    }

    /// Declares an output folder (created if missing): files under it may be written without
    /// declaring each; at commit, files matching `own` that this run did not write are removed.
    pub fn folder(&mut self, dir: &Path, own: &[&'static str]) -> Result<()> {
        let d = follow(dir)?;
        if let Ok(m) = std::fs::metadata(&d) {
            if !m.is_dir() {
                return Err(Error::file(shown(dir), "exists and is not a folder"));
            }
        }
        if let Some(input) = self.same_as_input(&d) {
            return Err(Error::file(shown(dir), format!("is also an input ({}); write to another folder", shown(input))));
        }
        self.make_folder(&d, dir)?;
        let probe = d.join(format!(".persona-probe.tmp{}", std::process::id()));
        File::create(&probe).map_err(|e| Error::file(shown(dir), format!("cannot create files in it ({e})")))?;
        let _ = std::fs::remove_file(&probe);
        self.folders.push(Folder { dir: d, own: own.to_vec() });
        Ok(())
    }

    /// Creates `dir` and its missing parents, remembering which (to remove them on failure), and
    /// removes the stale temporaries in it.
    fn make_folder(&mut self, dir: &Path, user: &Path) -> Result<()> {
        let mut missing = Vec::new();
        let mut d = dir;
        while !d.as_os_str().is_empty() && std::fs::symlink_metadata(d).is_err() {
            missing.push(d.to_path_buf());
            d = parent_of(d);
            if d == Path::new(".") {
                break;
            }
        }
        for m in missing.iter().rev() {
            std::fs::create_dir(m).map_err(|e| Error::file(shown(user), format!("creating {}: {e}", shown(m))))?;
            self.created.push(m.clone());
        }
        if self.cleaned.insert(dir.to_path_buf()) {
            remove_stale_temporaries(dir);
        }
        Ok(())
    }

    /// Writes output `p` (declared, or under a declared folder) to its temporary.
    pub fn write(&mut self, p: &Path, write: impl FnOnce(&mut File) -> std::io::Result<()>) -> Result<()> {
        let i = match self.by_shown.get(p) {
            Some(&i) => i,
            None => {
                let under = follow(parent_of(p)).map(|d| self.folders.iter().any(|f| d.starts_with(&f.dir)))?;
                if !under {
                    return Err(Error::Invalid(format!("{}: written without being declared as an output (a bug)", shown(p))));
                }
                self.file(p)?;
                self.outputs.len() - 1
            }
        };
        let o = &mut self.outputs[i];
        if o.written {
            return Err(Error::file(shown(p), "written twice by one command"));
        }
        let result = (|| {
            let mut f = File::create(&o.tmp)?;
            write(&mut f)?;
            f.sync_all()
        })();
        result.map_err(|e| Error::file(shown(p), e))?;
        o.written = true;
        Ok(())
    }

    /// Puts every written output in place (declared ones that were not written are dropped), then
    /// removes the folders' stale files of this command.
    pub fn commit(mut self) -> Result<()> {
        for o in &self.outputs {
            if !o.written {
                let _ = std::fs::remove_file(&o.tmp);
                continue;
            }
            let r = match &o.kind {
                Kind::New => std::fs::rename(&o.tmp, &o.target),
                Kind::Replace(perm) => std::fs::set_permissions(&o.tmp, perm.clone()).and_then(|_| std::fs::rename(&o.tmp, &o.target)),
                Kind::WriteThrough => (|| {
                    let mut src = File::open(&o.tmp)?;
                    let mut dst = std::fs::OpenOptions::new().write(true).open(&o.target)?;
                    std::io::copy(&mut src, &mut dst)?;
                    std::fs::remove_file(&o.tmp)
                })(),
            };
            r.map_err(|e| Error::file(shown(&o.shown), e))?;
        }
        let placed = |p: &Path| self.by_canon.get(&canonical(p)).is_some_and(|&i| self.outputs[i].written);
        for f in &self.folders {
            for pattern in &f.own {
                let (sub, file_pattern) = pattern.rsplit_once('/').unwrap_or(("", pattern));
                let Ok(entries) = std::fs::read_dir(f.dir.join(sub)) else {
                    continue;
                };
                for e in entries.flatten() {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let is_file = e.file_type().is_ok_and(|t| t.is_file());
                    if is_file && glob_match(file_pattern, &name) && !placed(&e.path()) {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        if self.committed {
            return;
        }
        for o in &self.outputs {
            let _ = std::fs::remove_file(&o.tmp);
        }
        for d in self.created.iter().rev() {
            let _ = std::fs::remove_dir(d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_and_owners() {
        assert!(glob_match("frame_*.png", "frame_0012.png"));
        assert!(!glob_match("frame_*.png", "contact_sheet.png"));
        assert!(!glob_match("frame_*.png", "frame_.pn"));
        assert!(glob_match("*.png", "3.png"));
        assert_eq!(temporary_owner(".a.png.tmp123"), Some(123));
        assert_eq!(temporary_owner(".subject.partial-77"), Some(77));
        assert_eq!(temporary_owner("a.png.tmp123"), None);
        assert_eq!(temporary_owner(".a.tmpx"), None);
    }

    #[test]
    fn all_or_nothing() {
        let d = std::env::temp_dir().join(format!("persona-outputs-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let (a, b) = (d.join("a.txt"), d.join("sub/b.txt"));
        std::fs::write(&a, "old").unwrap();
        let listing = || {
            let mut v: Vec<_> = walk(&d);
            v.sort();
            v
        };
        fn walk(d: &Path) -> Vec<String> {
            std::fs::read_dir(d).unwrap().flatten().flat_map(|e| if e.path().is_dir() { walk(&e.path()) } else { vec![e.path().display().to_string()] }).collect()
        }
        // Written but dropped: the old file stays, no temporary, no new folder.
        {
            let mut o = Outputs::new();
            o.file(&a).unwrap();
            o.folder(&d.join("sub"), &[]).unwrap();
            o.write(&a, |f| std::io::Write::write_all(f, b"new")).unwrap();
            o.write(&b, |f| std::io::Write::write_all(f, b"b")).unwrap();
        }
        assert_eq!(listing(), [a.display().to_string()]);
        assert!(!d.join("sub").exists());
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
        // Committed: both in place.
        let mut o = Outputs::new();
        o.file(&a).unwrap();
        o.folder(&d.join("sub"), &[]).unwrap();
        o.write(&a, |f| std::io::Write::write_all(f, b"new")).unwrap();
        o.write(&b, |f| std::io::Write::write_all(f, b"b")).unwrap();
        assert!(o.write(&d.join("elsewhere.txt"), |_| Ok(())).is_err(), "an undeclared output outside the folders");
        assert!(o.write(&a, |_| Ok(())).is_err(), "written twice");
        o.commit().unwrap();
        assert_eq!(listing(), [a.display().to_string(), b.display().to_string()]);
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "b");
        // check() writes nothing and names the input.
        let e = Outputs::check(&[&a], &[&a]).unwrap_err().to_string();
        assert!(e.contains("is also an input"), "{e}");
        assert_eq!(listing(), [a.display().to_string(), b.display().to_string()]);
        let _ = std::fs::remove_dir_all(&d);
    }
}
