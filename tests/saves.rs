//! A save interrupted at any point leaves the old file or the new one,
//! never a truncated one: first by failing the write at every stage, then
//! by killing a process that is saving.

use bevy_fauna::parts::save::{SaveStage, write_atomic, write_atomic_with};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fauna-save-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Contents of `len` bytes that differ everywhere from another `fill`.
fn version(fill: u8, len: usize) -> Vec<u8> {
    (0..len).map(|i| fill ^ (i % 251) as u8).collect()
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|f| f.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

#[test]
fn a_save_failing_at_any_stage_keeps_the_old_file_whole() {
    let dir = temp_dir("stages");
    let path = dir.join("cat.muscles.ron");
    let old = version(0x11, 300_000);
    let new = version(0x22, 300_000);
    write_atomic(&path, &old).unwrap();
    // Every stage the write goes through, found by a dry run.
    let mut stages = Vec::new();
    let probe = dir.join("probe.ron");
    write_atomic(&probe, &old).unwrap();
    write_atomic_with(&probe, &new, &mut |s| {
        stages.push(s);
        Ok(())
    })
    .unwrap();
    assert!(stages.contains(&SaveStage::Created) && stages.contains(&SaveStage::BackedUp));
    assert!(
        stages
            .iter()
            .filter(|s| matches!(s, SaveStage::Wrote(_)))
            .count()
            > 2
    );
    for fail in &stages {
        let err = write_atomic_with(&path, &new, &mut |s| {
            if s == *fail {
                Err(std::io::Error::other("disk full"))
            } else {
                Ok(())
            }
        });
        assert!(err.is_err(), "failing at {fail:?} was not reported");
        assert_eq!(std::fs::read(&path).unwrap(), old, "failed at {fail:?}");
        assert!(leftovers(&dir).is_empty(), "{:?}", leftovers(&dir));
    }
    // And a save that goes through replaces it, keeping the old as backup.
    write_atomic(&path, &new).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), new);
    assert_eq!(std::fs::read(dir.join("cat.muscles.ron.bak")).unwrap(), old);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_save_into_a_missing_directory_is_an_error_not_a_panic() {
    let dir = temp_dir("missing");
    let err = write_atomic(&dir.join("no/such/dir/x.ron"), b"()").unwrap_err();
    assert_eq!(err.kind(), std::io::ErrorKind::NotFound);
    let _ = std::fs::remove_dir_all(&dir);
}

const CHILD: &str = "FAUNA_SAVE_CHILD";
const LEN: usize = 2_000_000;

/// Run by the test below in a child process: saves two versions in turn
/// until killed. Not a test of its own: run alone it fails, saying so.
#[test]
#[ignore = "a helper the kill test runs in a child process; fails when run alone"]
fn save_forever() {
    let path = std::env::var(CHILD).unwrap_or_else(|_| {
        panic!("a helper, not a test: killing_a_process_while_it_saves_leaves_a_whole_file runs it with {CHILD} set")
    });
    let versions = [version(0x33, LEN), version(0x44, LEN)];
    for i in 0.. {
        write_atomic(Path::new(&path), &versions[i % 2]).unwrap();
    }
}

#[test]
fn killing_a_process_while_it_saves_leaves_a_whole_file() {
    let dir = temp_dir("kill");
    let path = dir.join("cat.skin.ron");
    let versions = [version(0x33, LEN), version(0x44, LEN)];
    write_atomic(&path, &versions[0]).unwrap();
    let exe = std::env::current_exe().unwrap();
    // Evidence that the child really saved (else every kill could land
    // before its first write and the test would prove nothing): the second
    // version on disk in some round, and the backup a save makes.
    let mut saw_second = 0;
    for round in 0..12u64 {
        let mut child = std::process::Command::new(&exe)
            .args(["--exact", "save_forever", "--ignored", "--nocapture"])
            .env(CHILD, &path)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Kill it at varying points of its save cycle.
        std::thread::sleep(Duration::from_millis(40 + round * 23));
        child.kill().unwrap();
        child.wait().unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert!(
            on_disk == versions[0] || on_disk == versions[1],
            "round {round}: the file is {} bytes and neither version",
            on_disk.len()
        );
        saw_second += (on_disk == versions[1]) as usize;
    }
    assert!(
        saw_second > 0,
        "no round found the child's second save on disk"
    );
    assert!(
        dir.join("cat.skin.ron.bak").exists(),
        "no save made a backup"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
