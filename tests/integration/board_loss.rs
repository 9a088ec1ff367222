//! A board lost mid-scan: `nbuv scan --views 3` with `backend = "grbl"` on
//! two stand-alone emulated boards (`nbuv rig emulate --axes 3`, separate
//! processes) and the simulated camera; one board's process is killed
//! (SIGKILL) while it moves. The scan must end within 1 s of that board's
//! next status period with exit 3, the surviving board held (`!`), waited
//! on until `Hold:0`, then soft-reset (0x18) exactly once (as the host's
//! `serial.log` and the board's own transcript both record); and, with the
//! board back (a new process on the same `--link` path), `nbuv scan
//! --resume` completes with the summary of an uninterrupted scan (the fully
//! simulated rig's, which `mixed_rig_cli` shows equal to the boards').

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant, SystemTime};

use crate::mixed_rig_cli::{ok, rig_file};
use crate::util::{nbuv, tempdir};

/// Emulated seconds per second of the boards: slow enough that the
/// scan's 30-60 mm moves take 0.4-0.7 s, several status periods.
const TIME_SCALE: &str = "2";
/// The GRBL backend's status period (`GrblOptions::status_interval`).
const STATUS_PERIOD: Duration = Duration::from_millis(200);

/// A stand-alone emulated board writing its transcript, killed (SIGKILL)
/// when dropped.
struct Board {
    child: Child,
    link: PathBuf,
}

impl Board {
    fn start(link: &Path, transcript: &Path) -> Board {
        // A killed board leaves its symlink behind, pointing at a pty that
        // is gone (or, reused, at another test's): wait for the new one.
        let _ = std::fs::remove_file(link);
        let child = Command::new(env!("CARGO_BIN_EXE_nbuv"))
            .args(["rig", "emulate", "--axes", "3", "--time-scale", TIME_SCALE])
            .arg("--link")
            .arg(link)
            .arg("--transcript")
            .arg(transcript)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start nbuv rig emulate");
        let t0 = Instant::now();
        while !link.exists() {
            assert!(t0.elapsed() < Duration::from_secs(10), "no {link:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
        Board {
            child,
            link: link.to_path_buf(),
        }
    }

    /// SIGKILL, as a board whose power or USB cable goes.
    fn kill(&mut self) {
        self.child.kill().expect("SIGKILL the board");
        let _ = self.child.wait();
    }
}

impl Drop for Board {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The fully simulated rig's summary (without the rig file's name).
fn simulated_summary() -> &'static serde_json::Value {
    static S: OnceLock<serde_json::Value> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempdir();
        let d = dir.path();
        let sim = rig_file(d, "sim.toml", None, false);
        let r = sim.display().to_string();
        ok(&nbuv(
            d,
            &[
                "scan", "--rig", &r, "--out", "sim", "--width", "160", "--views", "3",
            ],
        ));
        summary(&d.join("sim"))
    })
}

fn summary(run: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(run.join("summary.json")).expect("summary.json");
    let mut v: serde_json::Value = serde_json::from_str(&t).unwrap();
    v.as_object_mut().unwrap().remove("rig");
    v
}

fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(str::to_string)
        .collect()
}

/// A transcript entry: (wall-clock s since 1970, "rx"/"tx", text).
fn transcript(path: &Path) -> Vec<(f64, String, String)> {
    lines(path)
        .iter()
        .filter_map(|l| {
            let (t, rest) = l.split_once(' ')?;
            let (dir, text) = rest.split_once(' ').unwrap_or((rest, ""));
            Some((t.parse().ok()?, dir.to_string(), text.to_string()))
        })
        .collect()
}

fn unix_s(t: SystemTime) -> f64 {
    t.duration_since(SystemTime::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// Kill board `victim` (0: camera, A; 1: light, B) while it moves, after
/// `after_views` views are in the journal, and resume after it is back.
fn lose_a_board_mid_move(victim: usize, after_views: usize) {
    let reference = simulated_summary();
    let dir = tempdir();
    let d = dir.path();
    let links = [d.join("ttyA"), d.join("ttyB")];
    let logs = [d.join("boardA.log"), d.join("boardB.log")];
    let mut boards = [
        Board::start(&links[0], &logs[0]),
        Board::start(&links[1], &logs[1]),
    ];
    let rig = rig_file(d, "grbl.toml", Some([&links[0], &links[1]]), false);
    let r = rig.display().to_string();
    let err_path = d.join("scan.err");
    let mut scan = Command::new(env!("CARGO_BIN_EXE_nbuv"))
        .args([
            "scan", "--rig", &r, "--out", "run", "--width", "160", "--views", "3",
        ])
        .current_dir(d)
        .stdout(Stdio::null())
        .stderr(File::create(&err_path).unwrap())
        .spawn()
        .expect("start nbuv scan");
    let run = d.join("run");
    let watch = ScanWatch {
        err_path: &err_path,
        journal: run.join("journal.jsonl"),
        serial: run.join("serial.log"),
    };
    let port = format!("port={}", boards[victim].link.display());
    let run_line = wait_until_mid_move(&mut scan, &watch, &port, after_views);
    let killed_at = Instant::now();
    let killed_wall = SystemTime::now();
    boards[victim].kill();
    let code = wait_for_exit(&mut scan, killed_at);
    let took = killed_at.elapsed();
    let err = std::fs::read_to_string(&err_path).unwrap();
    eprintln!(
        "board {} killed mid-move ({run_line}) after {after_views} views: the scan exited {code:?} {:.3} s later",
        ["A", "B"][victim],
        took.as_secs_f64()
    );
    eprintln!("its error: {}", err.trim());
    check_the_stop(code, took, &err);
    let survivor = 1 - victim;
    check_the_survivor_was_held_then_reset(
        survivor,
        &logs[survivor],
        unix_s(killed_wall),
        &lines(&watch.serial),
        &format!("port={}", boards[survivor].link.display()),
    );

    // The board is back (a new process, the same path): resume.
    boards[victim] = Board::start(&links[victim], &d.join("back.log"));
    let o = ok(&nbuv(d, &["scan", "--resume", "run"]));
    assert!(o.contains("total_uncertainty"), "{o}");
    // Resumed, not started again: each (strategy, view) is in the journal
    // once and each frame was captured once.
    let j = lines(&watch.journal);
    assert_eq!(j.len(), 6, "{j:?}");
    assert_eq!(lines(&run.join("captures.log")).len(), 12);
    assert!(
        summary(&run) == *reference,
        "the resumed scan's summary differs from an uninterrupted one: U {} vs {}",
        summary(&run)["strategies"]["nbuv"]["total_uncertainty"],
        reference["strategies"]["nbuv"]["total_uncertainty"]
    );
}

/// The files a running scan writes that the test watches.
struct ScanWatch<'a> {
    err_path: &'a Path,
    journal: PathBuf,
    serial: PathBuf,
}

/// Wait for `after_views` views in the journal, then for a status report
/// of the board on `port` in Run at a feed above 0 (the host polls only
/// while it waits on motion): mid-move. Returns that report's log line.
fn wait_until_mid_move(
    scan: &mut Child,
    watch: &ScanWatch,
    port: &str,
    after_views: usize,
) -> String {
    let t0 = Instant::now();
    let from = loop {
        assert!(
            t0.elapsed() < Duration::from_secs(240),
            "the scan never reached a move after {after_views} views"
        );
        assert!(
            scan.try_wait().unwrap().is_none(),
            "the scan ended before the board was killed: {}",
            std::fs::read_to_string(watch.err_path).unwrap_or_default()
        );
        if lines(&watch.journal).len() >= after_views {
            break lines(&watch.serial).len();
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let moving = |l: &str| {
        l.contains("< <Run|")
            && l.ends_with(port)
            && l.split("|FS:")
                .nth(1)
                .and_then(|f| f.split(',').next())
                .and_then(|f| f.parse::<f64>().ok())
                .is_some_and(|feed| feed > 0.0)
    };
    loop {
        assert!(t0.elapsed() < Duration::from_secs(240), "no move seen");
        let l = lines(&watch.serial);
        if let Some(i) = (from..l.len()).find(|&i| moving(&l[i])) {
            return l[i].clone();
        }
        assert!(scan.try_wait().unwrap().is_none(), "the scan ended");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The scan's exit code; it must end within 20 s of `killed_at`.
fn wait_for_exit(scan: &mut Child, killed_at: Instant) -> Option<i32> {
    loop {
        if let Some(s) = scan.try_wait().unwrap() {
            return s.code();
        }
        assert!(
            killed_at.elapsed() < Duration::from_secs(20),
            "the scan did not end after the board was lost"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The scan stopped with exit 3 within a status period of the loss, said
/// the board is gone and how to resume, and nothing that contradicts it.
fn check_the_stop(code: Option<i32>, took: Duration, err: &str) {
    assert_eq!(code, Some(3), "{err}");
    assert!(
        took < STATUS_PERIOD + Duration::from_secs(1),
        "ended {took:?} after the kill"
    );
    assert!(
        err.contains("disconnected") || err.contains("EIO") || err.contains("closed"),
        "{err}"
    );
    assert!(
        err.contains("continue with `nbuv scan --resume run` (it connects anew and homes)"),
        "{err}"
    );
    // No rig-command hint contradicts it (the hardware error's own
    // "home again (--home)" is left out after a scan stop).
    for hint in ["--home", "--origin", "motion is locked"] {
        assert!(!err.contains(hint), "{hint:?} in {err}");
    }
}

/// The survivor got `!`, `?` until Hold:0, then 0x18, each exactly once in
/// the whole run, after the kill: in its own transcript (`log`) and in the
/// host's serial log (`serial`), where the lost board got none.
fn check_the_survivor_was_held_then_reset(
    survivor: usize,
    log: &Path,
    kill_s: f64,
    serial: &[String],
    survivor_port: &str,
) {
    let t = transcript(log);
    let find = |what: &str| -> Vec<usize> {
        (0..t.len())
            .filter(|&i| t[i].1 == "rx" && t[i].2 == what)
            .collect()
    };
    let (holds, resets) = (find("!"), find("<0x18>"));
    assert_eq!(
        (holds.len(), resets.len()),
        (1, 1),
        "the surviving board got {} feed holds and {} resets",
        holds.len(),
        resets.len()
    );
    let (h, z) = (holds[0], resets[0]);
    assert!(t[h].0 >= kill_s - 1e-3, "held before the kill");
    let held = (h..z).find(|&i| t[i].1 == "tx" && t[i].2.starts_with("<Hold:0|"));
    assert!(
        held.is_some(),
        "reset before the board reported Hold:0: {:?}",
        &t[h..=z]
    );
    eprintln!(
        "survivor {}: hold {:.3} s after the kill, Hold:0 {:.3} s, reset {:.3} s",
        ["A", "B"][survivor],
        t[h].0 - kill_s,
        t[held.unwrap()].0 - kill_s,
        t[z].0 - kill_s
    );
    let sent = |what: &str| {
        serial
            .iter()
            .filter(|l| l.contains(&format!(" > {what} port=")))
            .count()
    };
    let to_survivor = |what: &str| {
        serial
            .iter()
            .filter(|l| l.contains(&format!(" > {what} ")) && l.ends_with(survivor_port))
            .count()
    };
    assert_eq!((to_survivor("!"), to_survivor("<0x18>")), (1, 1));
    assert_eq!(
        (sent("!"), sent("<0x18>")),
        (1, 1),
        "the lost board got none"
    );
}

#[test]
fn losing_board_a_mid_move_stops_the_scan_and_resume_completes() {
    lose_a_board_mid_move(0, 1);
}

#[test]
fn losing_board_b_mid_move_stops_the_scan_and_resume_completes() {
    lose_a_board_mid_move(1, 4);
}
