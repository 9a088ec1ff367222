//! `nbuv scan` on the default rig with its water path traced (`[sim]
//! physics = "full"`: every order of scattering, not the estimator's
//! model) and the frames descattered with the multiple-scattering model
//! (`[medium] model = "multiple"`), at a reduced size.

use crate::util::{nbuv, tempdir};

const RIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/rig.toml");

/// The default rig with the path-traced water and the multiple model.
fn full_physics_rig() -> String {
    let rig = std::fs::read_to_string(RIG).unwrap();
    let mut text = rig.clone();
    for (from, to) in [
        ("\nmodel = \"single\"", "\nmodel = \"multiple\""),
        ("\n# physics = \"full\"", "\nphysics = \"full\" #"),
        ("\n# spp = 64", "\nspp = 64 #"),
    ] {
        assert!(text.contains(from), "rig.toml has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    text
}

#[test]
fn a_path_traced_scan_runs_end_to_end_with_the_multiple_model_unbiased() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("rig.toml"), full_physics_rig()).unwrap();
    let o = nbuv(
        d,
        &[
            "scan", "--rig", "rig.toml", "--out", "run", "--width", "96", "--views", "3",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(d.join("run/summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    let figure = |s: &str, k: &str| {
        summary["strategies"][s][k]
            .as_f64()
            .unwrap_or_else(|| panic!("{s}.{k} in {text}"))
    };
    // NBUV's U against the fixed light's is printed, not asserted: with
    // the predictor's scattering gains NBUV still ends above the fixed
    // light here (issue 20 open; docs/physics.md)
    eprintln!(
        "U nbuv {:.3}, fixed {:.3}",
        figure("nbuv", "total_uncertainty"),
        figure("fixed", "total_uncertainty")
    );
    // The single model on such frames (160 x 120, 32 paths, 3 and 4
    // views): albedo bias +2.0 and mean z-score 260, the medium's own
    // light taken for albedo; the multiple model: bias within 0.02, mean
    // z within 0.4.
    for s in ["nbuv", "fixed"] {
        let (bias, z_mean) = (figure(s, "albedo_bias"), figure(s, "z_mean"));
        eprintln!(
            "{s}: albedo bias {bias:.4}, mean z {z_mean:.2}, RMSE {:.4}",
            figure(s, "albedo_rmse")
        );
        assert!(bias.abs() < 0.05, "{s}: albedo bias {bias}");
        assert!(z_mean.abs() < 1.0, "{s}: mean z-score {z_mean}");
    }
}
