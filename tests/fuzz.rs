//! Fuzz and property targets for every parser of outside input: each
//! mutates valid seeds (numbers swapped for NaN, inf, 1e300, -1, 0, huge
//! integers; bytes flipped, inserted, deleted; lines duplicated, dropped,
//! truncated) and feeds them to the parser under `catch_unwind`. A panic
//! fails the target and prints the input; a case that stalls for 10 s
//! aborts the run (a hang), naming the target.
//!
//! In the test suite each target runs a CI-sized number of cases; the full
//! campaign (the README's table) is
//!
//! ```text
//! NBUV_FUZZ_CASES=1000000 cargo test --release --test fuzz -- --nocapture --test-threads 2
//! ```

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Once};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Cases per target: `NBUV_FUZZ_CASES`, default a CI-sized 3000.
fn cases() -> u64 {
    std::env::var("NBUV_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000)
}

const INTERESTING: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "1e-300",
    "-1",
    "0",
    "0.0",
    "-0.0",
    "9223372036854775807",
    "18446744073709551615",
    "-9223372036854775808",
    "4294967296",
    "1e9",
    "65536",
    "3.4e38",
    "\"\"",
    "[]",
    "{}",
    "true",
    "\"x\"",
    "1e30",
    "123456789012",
];

/// One mutation of `b`.
fn mutate_once(b: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
    if b.is_empty() {
        b.push(rng.gen());
        return;
    }
    match rng.gen_range(0..10) {
        // a number replaced by an interesting value
        0..=3 => {
            let starts: Vec<usize> = (0..b.len())
                .filter(|&i| {
                    (b[i].is_ascii_digit() || b[i] == b'-')
                        && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'.'))
                })
                .collect();
            if starts.is_empty() {
                return;
            }
            let s = starts[rng.gen_range(0..starts.len())];
            let mut e = s + 1;
            while e < b.len()
                && (b[e].is_ascii_alphanumeric() || b[e] == b'.' || b[e] == b'-' || b[e] == b'+')
            {
                e += 1;
            }
            let v = INTERESTING[rng.gen_range(0..INTERESTING.len())];
            b.splice(s..e, v.bytes());
        }
        4 => {
            let i = rng.gen_range(0..b.len());
            b[i] ^= 1 << rng.gen_range(0..8);
        }
        5 => {
            let i = rng.gen_range(0..=b.len());
            b.insert(i, rng.gen());
        }
        6 => {
            let i = rng.gen_range(0..b.len());
            let n = rng.gen_range(1..=16.min(b.len() - i));
            b.drain(i..i + n);
        }
        7 => {
            // duplicate or drop a line
            let lines: Vec<usize> = std::iter::once(0)
                .chain((0..b.len()).filter(|&i| b[i] == b'\n').map(|i| i + 1))
                .filter(|&i| i < b.len())
                .collect();
            let s = lines[rng.gen_range(0..lines.len())];
            let e = (s..b.len())
                .find(|&i| b[i] == b'\n')
                .map_or(b.len(), |i| i + 1);
            let line: Vec<u8> = b[s..e].to_vec();
            if rng.gen() {
                b.splice(s..s, line);
            } else {
                b.drain(s..e);
            }
        }
        8 => {
            let n = rng.gen_range(0..b.len());
            b.truncate(n);
        }
        _ => {
            // overwrite a stretch with bytes from elsewhere in the input
            let i = rng.gen_range(0..b.len());
            let j = rng.gen_range(0..b.len());
            let n = rng.gen_range(1..=8.min(b.len() - i.max(j)).max(1));
            for k in 0..n {
                if i + k < b.len() && j + k < b.len() {
                    b[i + k] = b[j + k];
                }
            }
        }
    }
}

/// Silence the default panic message (each panic is reported by the target).
fn quiet_panics() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| std::panic::set_hook(Box::new(|_| {})));
}

/// Run `target` on `cases()` mutations of `seeds`; panics are collected
/// and reported with their input; a stall of 10 s aborts.
fn fuzz(name: &str, seeds: &[Vec<u8>], target: impl Fn(&[u8])) {
    quiet_panics();
    let n = cases();
    let done = Arc::new(AtomicU64::new(0));
    let current = Arc::new(Mutex::new(Vec::<u8>::new()));
    let finished = Arc::new(AtomicU64::new(0));
    {
        let (done, current, finished) = (done.clone(), current.clone(), finished.clone());
        let name = name.to_string();
        std::thread::spawn(move || {
            let mut last = (u64::MAX, Instant::now());
            while finished.load(Ordering::SeqCst) == 0 {
                std::thread::sleep(Duration::from_millis(200));
                let d = done.load(Ordering::SeqCst);
                if d != last.0 {
                    last = (d, Instant::now());
                } else if last.1.elapsed() > Duration::from_secs(10) {
                    let input = current.lock().map(|c| c.clone()).unwrap_or_default();
                    eprintln!(
                        "fuzz {name}: HANG: case {d} made no progress for 10 s; input:\n{}",
                        String::from_utf8_lossy(&input)
                    );
                    std::process::abort();
                }
            }
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0x6e627576 ^ name.len() as u64);
    let mut panics: Vec<(String, Vec<u8>)> = Vec::new();
    let t0 = Instant::now();
    let mut slowest = Duration::ZERO;
    for case in 0..n {
        let mut input = seeds[(case as usize) % seeds.len()].clone();
        for _ in 0..rng.gen_range(1..=4) {
            mutate_once(&mut input, &mut rng);
        }
        if let Ok(mut c) = current.lock() {
            c.clone_from(&input);
        }
        let s = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| target(&input)));
        slowest = slowest.max(s.elapsed());
        if let Err(p) = r {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            if panics.len() < 5 {
                panics.push((msg, input));
            } else {
                panics.push((String::new(), Vec::new()));
            }
        }
        done.store(case + 1, Ordering::SeqCst);
    }
    finished.store(1, Ordering::SeqCst);
    eprintln!(
        "fuzz {name}: {n} cases, {} panics, 0 hangs, {:.1} s, slowest case {:.1} ms",
        panics.len(),
        t0.elapsed().as_secs_f64(),
        slowest.as_secs_f64() * 1e3
    );
    if let Some((msg, input)) = panics.first() {
        eprintln!(
            "fuzz {name}: first panic: {msg}\ninput:\n{}",
            String::from_utf8_lossy(input)
        );
        panic!(
            "fuzz {name}: {} of {n} cases panicked; the first: {msg}\ninput:\n{}",
            panics.len(),
            String::from_utf8_lossy(input)
        );
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn file(rel: &str) -> Vec<u8> {
    std::fs::read(Path::new(ROOT).join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

#[test]
fn fuzz_rig_file() {
    let path = Path::new(ROOT).join("rig.toml");
    fuzz("rig", &[file("rig.toml")], |b| {
        let _ = nbuv::config::RigConfig::parse(&text(b), &path);
    });
}

#[test]
fn fuzz_scene_file() {
    let seeds: Vec<Vec<u8>> = ["box-on-floor", "cube", "hills", "tank-v0"]
        .iter()
        .map(|s| file(&format!("scenes/{s}.toml")))
        .collect();
    let path = Path::new(ROOT).join("scenes/fuzz.toml");
    fuzz("scene", &seeds, |b| {
        let _ = nbuv::scene_file::SceneSpec::parse(&text(b), &path);
    });
}

#[test]
fn fuzz_calibration_files() {
    use nbuv::calibrate::files::{parse_medium_file, parse_sensor_file};
    let seeds = vec![
        b"[medium]\nbeta_per_m = 5.0\ng = 0.6\nomega = 0.9\nc0 = 5000.0\nexposure_s = 0.05\n[cone]\nhalf_angle_deg = 30.0\n".to_vec(),
        b"[sensor]\ngain_e_per_dn = 2.0\nread_noise_e = 3.0\nfull_well_e = 20000.0\nblack_level_dn = 64.0\n".to_vec(),
    ];
    let path = Path::new("calibration/fuzz.toml");
    fuzz("calibration", &seeds, |b| {
        let t = text(b);
        let _ = parse_medium_file(&t, path);
        let _ = parse_sensor_file(&t, path);
    });
}

#[test]
fn fuzz_frame_manifest() {
    let seed = b"units = \"linear\"\ne_per_unit = 1.0e4\nread_noise_e = 0.0\nmesh = \"relief.obj\"\n\n[camera]\nwidth = 256\nheight = 256\nfx = 221.7\nfy = 221.7\ncx = 128.0\ncy = 128.0\n\n[sheet]\ncenter_m = [0.0, 0.0, 0.0]\nhalf_size_m = [1.0, 1.0]\nalbedo = 0.9\n\n[light]\ndirection = [0.0, 0.0, -1.0]\nhalf_angle_deg = 30.0\n\n[[frame]]\nimage = \"a.npy\"\ndark = \"d.npy\"\nexposure_s = 1.0\ncamera = { position_m = [0.0, 0.0, 0.2], R_world_from_cam = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]] }\nlight = { position_m = [0.04, 0.0, 0.2] }\n\n[[frame]]\nimage = \"b.png\"\nexposure_s = 0.5\ncamera = { position_m = [0.1, 0.0, 0.2], look_at_m = [0.1, 0.0, 0.0], up = [0.0, 1.0, 0.0] }\nlight = { position_m = [0.0, 0.04, 0.2], direction = [0.0, 0.0, -1.0] }\n".to_vec();
    let path = Path::new("/nonexistent/set.toml");
    fuzz("manifest", &[seed], |b| {
        let _ = nbuv::frames::FrameSet::parse(&text(b), path);
    });
}

fn mesh_seeds() -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let obj = b"# a square\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n".to_vec();
    let ply = b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n".to_vec();
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&2u32.to_le_bytes());
    for tri in [
        [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
        [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
    ] {
        for v in [[0.0f32, 0.0, 1.0]].iter().chain(tri.iter()) {
            for c in v {
                stl.extend_from_slice(&c.to_le_bytes());
            }
        }
        stl.extend_from_slice(&0u16.to_le_bytes());
    }
    (obj, ply, stl)
}

#[test]
fn fuzz_meshes() {
    use nbuv::geometry::mesh_io::{parse_obj, parse_ply, parse_stl};
    let (obj, ply, stl) = mesh_seeds();
    fuzz("obj", &[obj], |b| {
        let _ = parse_obj(&text(b), "fuzz.obj");
    });
    fuzz("ply", &[ply], |b| {
        let _ = parse_ply(b, "fuzz.ply");
    });
    fuzz("stl", &[stl], |b| {
        let _ = parse_stl(b, "fuzz.stl");
    });
}

#[test]
fn fuzz_camera_yaml() {
    use nbuv::geometry::camera_yaml::{parse_opencv_yaml, parse_ros_camera_info};
    let ros = b"image_width: 640\nimage_height: 480\ncamera_name: tank_cam\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [600.5, 0, 321.25, 0, 601.5, 238.75, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.12, 0.03, 0.001, -0.002, 0.0]\n".to_vec();
    let cv = b"%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 600.5, 0., 321.25, 0., 601.5, 238.75, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.12, 0.03, 0.001, -0.002, 0. ]\n".to_vec();
    fuzz("camera-yaml", &[ros, cv], |b| {
        let t = text(b);
        if let Ok(k) = parse_ros_camera_info(&t, "fuzz.yaml") {
            let _ = k.validate();
        }
        if let Ok(k) = parse_opencv_yaml(&t, "fuzz.yaml") {
            let _ = k.validate();
        }
    });
}

fn journal_seed() -> Vec<u8> {
    let e = nbuv::journal::JournalEntry {
        strategy: "nbuv".into(),
        view: 3,
        camera_mm_commanded: [100.0, 80.0],
        light_mm_commanded: [140.0, 80.0],
        camera_mm_reported: [100.0, 80.0],
        light_mm_reported: [140.0, 80.0],
        led_duty: 1.0,
        exposure_s: 0.05,
        gain: 1.0,
        frames_averaged: 1,
        lit_file: "frames/nbuv_003_lit.npy".into(),
        dark_file: "frames/nbuv_003_dark.npy".into(),
        candidates_mm: vec![[120.0, 80.0], [160.0, 80.0]],
        gains: vec![1.5, 2.5],
        predicted_gain: Some(2.5),
        time: "2026-12-24T19:00:00Z".into(),
    };
    let mut s = String::new();
    for v in 0..3 {
        s.push_str(&nbuv::journal::encode(&nbuv::journal::JournalEntry {
            view: v,
            ..e.clone()
        }));
    }
    s.push_str(&serde_json::to_string(&e).unwrap()); // a line from before checksums
    s.push('\n');
    s.into_bytes()
}

#[test]
fn fuzz_journal_and_run_record() {
    let limits = nbuv::journal::EntryLimits {
        min_mm: [-5.0; 4],
        max_mm: [305.0; 4],
    };
    fuzz("journal", &[journal_seed()], |b| {
        let r = nbuv::journal::parse(&text(b));
        for e in &r.entries {
            let _ = e.check(&limits);
        }
        let _ = r.warnings(Path::new("journal.jsonl"), None);
    });
    let run = b"{\n  \"rig\": \"rig.toml\",\n  \"width\": 160,\n  \"views\": 4,\n  \"strategy\": \"both\"\n}".to_vec();
    fuzz("run.json", &[run], |b| {
        let _ = nbuv::cli::parse_run_record(&text(b));
    });
}

#[test]
fn fuzz_npy() {
    let dir = tempfile::tempdir().unwrap();
    let mut seeds = Vec::new();
    let p = dir.path().join("a.npy");
    nbuv::io::npy::write_npy(&p, 3, 2, &[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
    seeds.push(std::fs::read(&p).unwrap());
    nbuv::io::npy::write_npy(&p, 2, 2, &[1u16, 2, 3, 4]).unwrap();
    seeds.push(std::fs::read(&p).unwrap());
    let path = Path::new("fuzz.npy");
    fuzz("npy", &seeds, |b| {
        let _ = nbuv::io::npy::parse_npy::<f32>(path, b);
        let _ = nbuv::io::npy::parse_npy::<u16>(path, b);
    });
}

#[test]
fn fuzz_grbl_replies_on_the_host() {
    use nbuv::hw::grbl::protocol::{parse_line, LineBuffer, RawLine};
    let seed = b"Grbl 1.1h ['$' for help]\r\n[MSG:'$H'|'$X' to unlock]\r\nok\r\nerror:9\r\nALARM:1\r\n<Idle|MPos:0.000,10.000,-2.500|FS:0,0|WCO:0.000,0.000,0.000>\r\n<Run|MPos:1.000,2.000,3.000,4.000,5.000|Bf:15,128|FS:500,0|Pn:XY|Ov:100,100,100|A:S>\r\n<Hold:0|WPos:1.0,2.0,3.0|FS:0,0>\r\n$110=500.000\r\n$22=1\r\n[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]\r\n[G54:0.000,0.000,0.000]\r\n[VER:1.1h.20190825:]\r\n[OPT:V,15,128]\r\n[PRB:0.000,0.000,0.000:0]\r\n".to_vec();
    fuzz("grbl-replies", &[seed], |b| {
        let mut lb = LineBuffer::new();
        lb.push(b);
        lb.push(b"\n");
        while let Some(l) = lb.next_line() {
            if let RawLine::Line(l) = l {
                if let Ok(r) = parse_line(&l) {
                    let _ = format!("{r:?}");
                }
            }
        }
    });
}

#[test]
fn fuzz_gcode_on_the_firmware() {
    use nbuv_emulator::sim::{SimFirmware, SimRig};
    use nbuv_firmware::profile::DEFAULT_PROFILE;
    let seed = b"$X\n$H\nG21 G90\nG0 X10 Y5\nG1 X20 Y10 F500\n?\nG10 L20 P1 X0 Y0\nG92 X1\n$#\n$G\n$$\n$110=800\nM3 S500\nM5\n$J=G91 X1 F100\n!~\x18\x85G4 P0.1\n$RST=#\n$SLP\nG28\nG53 G0 X1\nM30\n".to_vec();
    let profile = DEFAULT_PROFILE;
    fuzz("gcode", &[seed], |b| {
        let rig = SimRig::new(&profile);
        let mut fw = SimFirmware::new(rig.pins(), profile);
        let mut t_us = 0u64;
        let mut out = [0u8; 512];
        for chunk in b.chunks(16) {
            fw.feed(chunk);
            t_us += 2_000;
            fw.tick(t_us);
            while fw.drain_tx(&mut out) > 0 {}
        }
        // let motion and homing run a simulated second
        for _ in 0..100 {
            t_us += 10_000;
            fw.tick(t_us);
            while fw.drain_tx(&mut out) > 0 {}
        }
    });
}
