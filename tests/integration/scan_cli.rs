//! `nbuv scan` as a process: killed with SIGKILL at a random view, or
//! stopped by Ctrl-C, then resumed, it ends with the same summary as an
//! uninterrupted run; `nbuv fuse` redoes the fusion offline.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{nbuv, tempdir};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");

fn scan_args(out: &str) -> Vec<String> {
    [
        "scan", "--rig", RIG, "--out", out, "--width", "160", "--views", "4",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

// long: one scenario: start, kill, resume, compare with an uninterrupted run
#[test]
fn killed_process_resumes_to_the_same_summary() {
    let dir = tempdir();
    let d = dir.path();
    let a = nbuv(
        d,
        &scan_args("a")
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>(),
    );
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));

    // a "random" view of the 8 (2 strategies x 4 views): from the clock,
    // printed so that a failure can be reproduced
    let kill_after = 1 + (Instant::now().elapsed().subsec_nanos() ^ std::process::id()) % 6;
    eprintln!("killing after {kill_after} journalled views");
    let mut child = Command::new(env!("CARGO_BIN_EXE_nbuv"))
        .args(scan_args("b"))
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let journal = d.join("b/journal.jsonl");
    let t0 = Instant::now();
    loop {
        let n = std::fs::read_to_string(&journal).map_or(0, |s| s.lines().count());
        if n as u32 >= kill_after || t0.elapsed() > Duration::from_secs(120) {
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let _ = child.kill();
    child.wait().unwrap();
    assert!(!d.join("b/summary.json").exists(), "killed before the end");

    let mut resume = scan_args("b");
    resume[4] = "ignored".into();
    resume.splice(3..5, ["--resume".to_string(), "b".to_string()]);
    let r = nbuv(d, &resume.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let sa = std::fs::read_to_string(d.join("a/summary.json")).unwrap();
    let sb = std::fs::read_to_string(d.join("b/summary.json")).unwrap();
    assert_eq!(sa, sb, "resumed after SIGKILL at view {kill_after}");

    // offline fusion of the recorded frames reproduces the summary
    std::fs::remove_file(d.join("a/summary.json")).unwrap();
    // (camera size, views and strategies come from the run's run.json)
    let f = nbuv(d, &["fuse", "a", "--rig", RIG]);
    assert!(f.status.success(), "{}", String::from_utf8_lossy(&f.stderr));
    assert_eq!(
        std::fs::read_to_string(d.join("a/summary.json")).unwrap(),
        sa
    );

    // Ctrl-C (SIGINT) mid-scan: a safe stop with its own exit code, the
    // journal kept, and the resumed run ends like the uninterrupted one
    let child = Command::new(env!("CARGO_BIN_EXE_nbuv"))
        .args(scan_args("c"))
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let journal = d.join("c/journal.jsonl");
    let t0 = Instant::now();
    while std::fs::read_to_string(&journal).map_or(0, |s| s.lines().count()) < 2
        && t0.elapsed() < Duration::from_secs(120)
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "says how to resume: {err}");
    assert!(!d.join("c/summary.json").exists());
    let kept = std::fs::read_to_string(&journal).unwrap().lines().count();
    assert!((2..8).contains(&kept), "{kept} views journalled");
    let mut resume = scan_args("c");
    resume.splice(3..5, ["--resume".to_string(), "c".to_string()]);
    let r = nbuv(d, &resume.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        std::fs::read_to_string(d.join("c/summary.json")).unwrap(),
        sa,
        "resumed after Ctrl-C"
    );

    // a new scan over a recorded run is refused with the configuration code
    let again = nbuv(
        d,
        &scan_args("a")
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>(),
    );
    assert_eq!(again.status.code(), Some(2));
}

#[test]
fn without_out_each_scan_gets_a_fresh_run_directory() {
    let dir = tempdir();
    let d = dir.path();
    let args = [
        "scan",
        "--rig",
        RIG,
        "--width",
        "64",
        "--views",
        "1",
        "--strategy",
        "fixed",
    ];
    for want in ["runs/scan", "runs/scan-2"] {
        let r = nbuv(d, &args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        assert!(
            String::from_utf8_lossy(&r.stdout).contains(want),
            "prints where the outputs are"
        );
        assert!(d.join(want).join("summary.json").exists(), "{want}");
    }
}

#[test]
fn a_run_directory_without_a_scan_exits_4_and_is_not_created() {
    let dir = tempdir();
    let d = dir.path();
    for args in [
        vec!["scan", "--rig", RIG, "--resume", "missing"],
        vec!["fuse", "--rig", RIG, "missing"],
    ] {
        let o = nbuv(d, &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{args:?}: {err}");
        assert!(
            err.contains("missing") && err.contains("no scan recorded"),
            "{err}"
        );
        assert!(
            !d.join("missing").exists(),
            "{args:?} created the directory"
        );
    }
    // a broken run.json names itself and exits 4 too
    std::fs::create_dir(d.join("broken")).unwrap();
    std::fs::write(d.join("broken/run.json"), "{ not json").unwrap();
    let o = nbuv(d, &["scan", "--rig", RIG, "--resume", "broken"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("run.json") && err.contains("not a run record"),
        "{err}"
    );
}

#[test]
fn a_broken_rig_file_exits_2_before_any_run_folder() {
    let dir = tempdir();
    let d = dir.path();
    let text = std::fs::read_to_string(RIG).unwrap();
    let broken = text.replacen("exposure_s = 0.05", "exposure_s = \"soon\"", 1);
    assert_ne!(broken, text);
    std::fs::write(d.join("rig.toml"), broken).unwrap();
    let o = nbuv(d, &["scan", "--rig", "rig.toml", "--out", "run"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("rig.toml") && err.contains("exposure_s"),
        "{err}"
    );
    assert!(!d.join("run").exists());
}
