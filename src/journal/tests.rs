use super::*;

fn entry(view: usize) -> JournalEntry {
    JournalEntry {
        strategy: "nbuv".into(),
        view,
        camera_mm_commanded: [-450.0, -200.0],
        light_mm_commanded: [-390.0, -200.0],
        camera_mm_reported: [-450.0, -200.0],
        light_mm_reported: [-390.0, -200.0],
        led_duty: 0.8,
        exposure_s: 0.05,
        gain: 1.0,
        frames_averaged: 1,
        lit_file: format!("frames/nbuv_{view:03}_lit.npy"),
        dark_file: format!("frames/nbuv_{view:03}_dark.npy"),
        candidates_mm: vec![[-430.0, -200.0]],
        gains: vec![12.5],
        predicted_gain: Some(12.5),
        time: "2026-12-24T18:00:00Z".into(),
    }
}

fn limits() -> EntryLimits {
    EntryLimits {
        min_mm: [-1000.0; 4],
        max_mm: [0.0; 4],
    }
}

#[test]
fn a_line_round_trips_and_ends_with_its_checksum() {
    let line = encode(&entry(3));
    assert!(line.ends_with("\"}\n"), "{line}");
    assert!(line.contains(",\"crc32\":\""), "{line}");
    let back = decode(line.trim_end()).unwrap();
    assert_eq!(back, entry(3));
}

#[test]
fn no_truncation_of_a_line_is_taken_for_a_record() {
    let line = encode(&entry(7));
    let body = line.trim_end();
    for cut in 0..body.len() {
        assert!(
            decode(&body[..cut]).is_err(),
            "accepted a line cut at {cut}"
        );
    }
}

#[test]
fn a_changed_byte_fails_the_checksum() {
    let line = encode(&entry(2));
    let changed = line.replacen("\"view\":2", "\"view\":5", 1);
    assert_ne!(line, changed);
    assert_eq!(decode(changed.trim_end()).unwrap_err(), "checksum mismatch");
}

#[test]
fn a_line_from_before_checksums_is_accepted() {
    let old = serde_json::to_string(&entry(1)).unwrap();
    assert_eq!(decode(&old).unwrap(), entry(1));
}

#[test]
fn a_garbage_line_in_the_middle_drops_only_itself() {
    let text = format!(
        "{}{}garbage \u{1} here\n{}{}",
        encode(&entry(0)),
        encode(&entry(1)),
        encode(&entry(2)),
        encode(&entry(3))
    );
    let r = parse(&text);
    let views: Vec<usize> = r.entries.iter().map(|e| e.view).collect();
    assert_eq!(views, [0, 1, 2, 3]);
    assert_eq!(r.damaged.len(), 1);
    assert_eq!(r.damaged[0].line, 3);
}

#[test]
fn a_torn_last_line_is_named_with_its_view() {
    let full = encode(&entry(4));
    let text = format!("{}{}", encode(&entry(3)), &full[..full.len() / 2]);
    let r = parse(&text);
    assert_eq!(r.entries.len(), 1);
    assert_eq!(r.damaged.len(), 1);
    assert!(r.damaged[0].why.starts_with("torn"), "{}", r.damaged[0].why);
    assert_eq!(r.damaged[0].view, Some(("nbuv".into(), 4)));
}

/// A change that makes an entry impossible.
type Spoil = Box<dyn Fn(&mut JournalEntry)>;

#[test]
fn impossible_entries_are_refused_with_their_field() {
    let cases: Vec<(&str, Spoil)> = vec![
        ("exposure_s", Box::new(|e| e.exposure_s = 0.0)),
        ("exposure_s", Box::new(|e| e.exposure_s = f64::NAN)),
        (
            "camera_mm_reported",
            Box::new(|e| e.camera_mm_reported[0] = 1e300),
        ),
        (
            "light_mm_commanded",
            Box::new(|e| e.light_mm_commanded[1] = f64::INFINITY),
        ),
        ("led_duty", Box::new(|e| e.led_duty = 2.0)),
        ("gain", Box::new(|e| e.gain = -1.0)),
        ("frames_averaged", Box::new(|e| e.frames_averaged = 0)),
        ("lit_file", Box::new(|e| e.lit_file = "/etc/passwd".into())),
        (
            "lit_file",
            Box::new(|e| e.lit_file = "frames/../../secret.npy".into()),
        ),
        (
            "dark_file",
            Box::new(|e| e.dark_file = "elsewhere/x.npy".into()),
        ),
        ("gains", Box::new(|e| e.gains[0] = f64::NAN)),
    ];
    assert!(entry(0).check(&limits()).is_ok());
    for (field, change) in cases {
        let mut e = entry(0);
        change(&mut e);
        let (f, why) = e.check(&limits()).unwrap_err();
        assert_eq!(f, field, "{why}");
    }
}

#[test]
fn an_impossible_entry_in_a_file_names_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("journal.jsonl");
    let mut bad = entry(1);
    bad.exposure_s = 0.0;
    std::fs::write(&path, format!("{}{}", encode(&entry(0)), encode(&bad))).unwrap();
    let e = read(&path, &limits()).unwrap_err().to_string();
    assert!(e.contains("journal.jsonl: line 2: exposure_s"), "{e}");
}

#[test]
fn opening_sets_damaged_lines_aside_and_appends_on_a_fresh_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("journal.jsonl");
    let torn = encode(&entry(2));
    let text = format!(
        "{}not json\n{}{}",
        encode(&entry(0)),
        encode(&entry(1)),
        &torn[..40]
    );
    std::fs::write(&path, &text).unwrap();
    let (mut j, replay, aside) = Journal::open(&path, &limits()).unwrap();
    assert_eq!(replay.entries.len(), 2);
    assert_eq!(replay.damaged.len(), 2);
    let aside = aside.unwrap();
    assert!(aside.ends_with("journal.jsonl.damaged-1"));
    let kept = std::fs::read_to_string(&aside).unwrap();
    assert!(
        kept.contains("not json") && kept.contains(&torn[..40]),
        "{kept}"
    );
    let w = replay.warnings(&path, Some(&aside));
    assert!(
        w[1].contains("line 4") && w[1].contains("view 2 of nbuv"),
        "{w:?}"
    );
    j.append(&entry(2)).unwrap();
    let again = read(&path, &limits()).unwrap();
    let views: Vec<usize> = again.entries.iter().map(|e| e.view).collect();
    assert_eq!(views, [0, 1, 2]);
    assert!(again.damaged.is_empty());
    // a second damage goes to a second file, the first is kept
    std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .unwrap()
        .write_all(b"{\"strategy\":\"nbuv\",\"vi")
        .unwrap();
    let (_, _, aside2) = Journal::open(&path, &limits()).unwrap();
    assert!(aside2.unwrap().ends_with("journal.jsonl.damaged-2"));
    assert!(aside.exists());
}

#[test]
fn an_orphaned_frame_is_moved_aside_not_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("nbuv_002_lit.npy");
    assert_eq!(set_aside_orphan(&f).unwrap(), None);
    std::fs::write(&f, b"first").unwrap();
    let a = set_aside_orphan(&f).unwrap().unwrap();
    assert!(!f.exists());
    assert_eq!(std::fs::read(&a).unwrap(), b"first");
    std::fs::write(&f, b"second").unwrap();
    let b = set_aside_orphan(&f).unwrap().unwrap();
    assert_ne!(a, b);
    assert_eq!(std::fs::read(&b).unwrap(), b"second");
}
