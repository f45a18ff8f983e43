//! Which file system holds the database: SQLite's default journal (WAL) needs shared memory
//! between the processes that open the file, which network file systems (NFS, Lustre, CIFS,
//! ...) do not provide reliably, so a study database there should use `--journal-mode
//! delete`. Read from `/proc/self/mountinfo` (Linux); elsewhere nothing is known and nothing
//! is said.

use std::path::{Path, PathBuf};

/// File system types on which SQLite's WAL mode is unsafe (shared-memory index across hosts).
const NETWORK: &[&str] = &[
    "nfs",
    "nfs4",
    "lustre",
    "cifs",
    "smb3",
    "smbfs",
    "gpfs",
    "beegfs",
    "ceph",
    "glusterfs",
    "fuse.glusterfs",
    "fuse.sshfs",
    "fuse.s3fs",
    "9p",
    "panfs",
    "afs",
];

/// The network file system type holding `path` (a file, or a file yet to be created), if it
/// is on one.
pub fn network_file_system(path: &Path) -> Option<String> {
    let mountinfo = std::fs::read_to_string("/proc/self/mountinfo").ok()?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let dir = dir.canonicalize().ok()?;
    network_type_in(&mountinfo, &dir)
}

/// The file system type of the mount holding absolute path `dir`, per `mountinfo` (the
/// format of `/proc/self/mountinfo`), when it is a network one.
pub fn network_type_in(mountinfo: &str, dir: &Path) -> Option<String> {
    let mut best: Option<(PathBuf, String)> = None;
    for line in mountinfo.lines() {
        // ID PARENT MAJ:MIN ROOT MOUNT_POINT OPTIONS [OPTIONAL...] - FSTYPE SOURCE SUPER
        let fields: Vec<&str> = line.split_whitespace().collect();
        let Some(sep) = fields.iter().position(|f| *f == "-") else {
            continue;
        };
        let (Some(mount), Some(fs)) = (fields.get(4), fields.get(sep + 1)) else {
            continue;
        };
        let mount = PathBuf::from(unescape(mount));
        if dir.starts_with(&mount)
            && best
                .as_ref()
                .is_none_or(|(b, _)| mount.components().count() >= b.components().count())
        {
            best = Some((mount, fs.to_string()));
        }
    }
    best.map(|(_, fs)| fs)
        .filter(|fs| NETWORK.contains(&fs.as_str()))
}

/// mountinfo escapes space, tab, newline and backslash as octal (`\040`).
fn unescape(field: &str) -> String {
    let mut out = String::new();
    let mut chars = field.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\\' {
            let code: String = chars.by_ref().take(3).collect();
            match u8::from_str_radix(&code, 8) {
                Ok(b) => out.push(b as char),
                Err(_) => {
                    out.push('\\');
                    out.push_str(&code);
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const MOUNTINFO: &str = "\
22 1 8:1 / / rw,relatime shared:1 - ext4 /dev/sda1 rw
40 22 0:35 / /home rw,relatime shared:20 - nfs4 fs01:/export/home rw,vers=4.2
41 40 8:2 / /home/alice/local\\040disk rw - xfs /dev/sdb1 rw
42 22 0:36 / /lustre/scratch rw - lustre 10.0.0.1@o2ib:/scratch rw
";

    #[test]
    fn the_deepest_mount_decides() {
        let t = |p: &str| network_type_in(MOUNTINFO, Path::new(p));
        assert_eq!(t("/home/alice/studies").as_deref(), Some("nfs4"));
        assert_eq!(t("/lustre/scratch/alice").as_deref(), Some("lustre"));
        assert_eq!(t("/tmp"), None, "ext4 is local");
        assert_eq!(
            t("/home/alice/local disk/x"),
            None,
            "an escaped local mount point"
        );
        // A prefix of a name is not a parent.
        assert_eq!(t("/homework"), None);
    }
}
