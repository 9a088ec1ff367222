//! Calibration through the simulated rig: the GRBL backend moves the
//! emulated carriages through the white-sheet states, the LED follows the
//! controller's PWM, the rendered camera adds photon and read noise; the
//! fits must recover the truth of `[sim]`.

use std::path::Path;

use nbuv::calibrate::cone::fit_cone;
use nbuv::calibrate::medium::{fit_medium, MediumFitOptions};
use nbuv::calibrate::ptc::{photon_transfer, PtcOptions};
use nbuv::config::RigConfig;
use nbuv::hw::Plotter;
use nbuv::rig::{Rig, RigOptions, TankContents};

fn config(beta: f64, g: f64) -> RigConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("rig.toml");
    let mut c = RigConfig::load(&path).expect("rig.toml");
    c.camera.intrinsics = nbuv::geometry::Intrinsics::from_hfov(320, 240, 60f64.to_radians());
    c.geometry.intrinsics = c.camera.intrinsics;
    let sim = c.sim.as_mut().unwrap();
    sim.medium.beta_per_m = beta;
    sim.medium.g = g;
    // keep the brightest pixel below the full well whatever the water
    sim.c0 = 5000.0 * (-2.0 * (5.0 - beta) * 0.2f64).exp();
    c
}

fn open(c: &RigConfig) -> Rig {
    let mut rig = Rig::open(
        c,
        RigOptions {
            contents: TankContents::Sheet,
            time_scale: Some(40.0),
            ..RigOptions::default()
        },
    )
    .unwrap();
    rig.plotter.home().unwrap();
    rig
}

#[test]
fn medium_and_cone_are_recovered_on_the_simulated_rig() {
    for (beta, g) in [(2.5, 0.6), (5.0, 0.8), (5.0, 0.6)] {
        let c = config(beta, g);
        let sim = c.sim.clone().unwrap();
        let mut rig = open(&c);
        let sheet = c.calibration.sheet.clone().unwrap();
        let k = sim.sensor.gain_e_per_dn;
        let frames = rig
            .capture_sheet_frames(&sheet, k, 0.98 * sim.sensor.full_well_e / k, |_, _| {})
            .unwrap();
        assert!(rig.safe_shutdown().is_empty());
        let cone = fit_cone(&sheet.sheet, &frames, 6f64.to_radians()).unwrap();
        let truth_cone = c.geometry.light_half_angle_rad;
        assert!(
            (cone.half_angle_rad.value - truth_cone).abs() < 0.05f64.to_radians(),
            "{cone:?}"
        );
        let fit = fit_medium(
            &sheet.sheet,
            &frames,
            &MediumFitOptions {
                read_noise_e: sim.sensor.read_noise_e,
                ..MediumFitOptions::default()
            },
        )
        .unwrap();
        let msg = format!("beta {beta} g {g} c0 {}: {fit:?}", sim.c0);
        assert!(fit.warnings.is_empty(), "{msg}");
        assert!((fit.beta_per_m.value / beta - 1.0).abs() < 0.02, "{msg}");
        assert!((fit.g.value - g).abs() < 0.03, "{msg}");
        assert!((fit.c0.value / sim.c0 - 1.0).abs() < 0.02, "{msg}");
        assert!(fit.beta_per_m.covers(beta, 3.0), "{msg}");
        assert!(fit.g.covers(g, 3.0), "{msg}");
        assert!(fit.c0.covers(sim.c0, 3.0), "{msg}");
    }
}

#[test]
fn photon_transfer_on_the_simulated_rig() {
    let c = config(5.0, 0.6);
    let sim = c.sim.clone().unwrap();
    let mut rig = open(&c);
    let (darks, flats) = rig
        .capture_ptc_pairs(&c.calibration.ptc_exposures_s, |_, _| {})
        .unwrap();
    assert!(rig.safe_shutdown().is_empty());
    let cal = photon_transfer(&darks, &flats, &PtcOptions::default()).unwrap();
    let k = sim.sensor.gain_e_per_dn;
    assert!((cal.gain_e_per_dn.value / k - 1.0).abs() < 0.03, "{cal:?}");
    assert!(
        (cal.read_noise_e.value / sim.sensor.read_noise_e - 1.0).abs() < 0.05,
        "{:?}",
        cal.read_noise_e
    );
}
