//! The planning loop on simulated frames: the done-when tests of the
//! estimation and planning issue.

use std::sync::OnceLock;

use nbuv::estimate::quality::face_means;
use nbuv::estimate::{QualityParams, ViewQuality, Q_PRIOR};
use nbuv::geometry::{Bvh, SpotLight};
use nbuv::math::Vec3;
use nbuv::plan::frames::{frame_quality, render_view};
use nbuv::plan::greedy::sparse_gain;
use nbuv::plan::model::r_min_from_nadir;
use nbuv::plan::predict::predict_faces;
use nbuv::plan::{
    predict_quality, simulate, CameraGeometry, ScanModel, SimConfig, SimReport, View,
};
use nbuv::render::{surface_shadows, PrimaryVisibility, RenderSettings};
use nbuv::scenes::builtin;

use crate::util::{nbuv, tempdir};

/// The hills scan of the reference configuration (8 views, 288 candidates),
/// shared by the tests that read it.
fn hills() -> &'static SimReport {
    static R: OnceLock<SimReport> = OnceLock::new();
    R.get_or_init(|| simulate(&SimConfig::for_scene("hills").unwrap()).unwrap())
}

#[test]
fn hills_nbuv_greedy_has_lower_total_uncertainty_than_the_fixed_baseline() {
    let r = hills();
    let u = |n: &str| r.strategy(n).unwrap().total_uncertainty;
    let (avg, ml, nbuv) = (u("fixed_average"), u("fixed_ml"), u("nbuv_greedy"));
    eprintln!("hills U: fixed_average {avg:.2}, fixed_ml {ml:.2}, nbuv_greedy {nbuv:.2}");
    assert!(
        nbuv < ml,
        "NBUV {nbuv} vs fixed baseline with ML fusion {ml}"
    );
    assert!(
        nbuv < avg,
        "NBUV {nbuv} vs fixed baseline with averaging {avg}"
    );
    // the entropy ranks them alike
    let h = |n: &str| r.strategy(n).unwrap().entropy;
    assert!(h("nbuv_greedy") < h("fixed_ml"));
}

/// Fraction of the seen surface inside the light's cone that the light
/// does not reach directly (cast or attached shadow; exact shadow rays).
fn shadowed_fraction(bvh: &Bvh, view: &View, k: nbuv::geometry::Intrinsics) -> f64 {
    let cam = view.camera(k);
    let p = PrimaryVisibility::compute(&cam, bvh);
    let lit = surface_shadows(&p, None, bvh, &view.light);
    let (mut inside, mut dark) = (0usize, 0usize);
    for (h, &l) in p.hits.iter().zip(&lit) {
        if let Some(h) = h {
            // attached shadows (slopes facing away) count too: the hills are
            // too gentle to cast shadows at these light elevations
            if view.light.in_cone(h.point) {
                inside += 1;
                dark += (!l) as usize;
            }
        }
    }
    dark as f64 / inside.max(1) as f64
}

// long: one scenario: a hill, its shadow and the chosen light
/// In the built-in `hills` scene no candidate light casts a shadow inside
/// its cone (the hills are too gentle for lights at the camera's altitude),
/// so the shadow-side criterion is tested on one steep hill: the camera 4 cm
/// to the +x side of its summit, the paper's candidates on the x axis
/// (4 radii x 2 sides x 9 orientations), a fresh scan.
/// The light the planner chooses must leave less of the camera's view in
/// shadow than the same light mirrored through the camera, and that mirror
/// must cast a visible shadow (else the test would say nothing).
#[test]
fn over_a_hill_the_chosen_light_is_on_the_side_away_from_its_shadow() {
    let hill = |x: f64, y: f64| 0.15 * (-(x * x + y * y) / (2.0 * 0.04 * 0.04)).exp();
    let mesh = nbuv::scenes::heightfield(-0.4, -0.3, 0.8, 0.6, 160, 120, hill, "steep-hill");
    let surface = nbuv::geometry::Surface::new(mesh, nbuv::geometry::Albedo::Uniform(0.5));
    let bvh = Bvh::new(&surface.mesh);
    let cfg = SimConfig::for_scene("hills").unwrap();
    let k = cfg.intrinsics();
    let model = ScanModel::new(
        &surface,
        &bvh,
        nbuv::optics::Medium::new(5.0, 0.6),
        nbuv::optics::Sensor::default(),
        k,
        0.5,
        QualityParams::new(r_min_from_nadir(&k, 0.4, 0.25)),
    );
    let c = Vec3::new(0.04, 0.0, 0.4);
    let down = -Vec3::Z;
    // the paper's candidates on the path's axis (x): the side of the hill is
    // the question; lights beside the path (y) tie with their mirror image
    let lights: Vec<SpotLight> = nbuv::plan::paper_288(
        c,
        [0.04, 0.08, 0.12, 0.16],
        cfg.light,
        &nbuv::plan::TravelEnvelope::unbounded(),
    )
    .into_iter()
    .filter(|l| (l.position.y - c.y).abs() < 1e-9)
    .collect();
    assert_eq!(lights.len(), 72);
    let cam = View {
        camera_position_m: c,
        camera_forward: down,
        camera_up: Vec3::Y,
        light: lights[0],
    }
    .camera(k);
    let geom = CameraGeometry::compute(&model, &cam, &cfg.predictor);
    let q_ml = vec![Q_PRIOR; model.faces()];
    let choice = nbuv::plan::choose_light(&model, &geom, &lights, &q_ml, &cfg.predictor).unwrap();
    // the shared per-position light maps of the search agree with a map of
    // each light's own (shadows present here)
    for i in [0, 13, 40, 71, choice.index] {
        let own = sparse_gain(
            &model.lambda,
            &q_ml,
            &predict_quality(&model, &geom, &lights[i], &cfg.predictor),
        );
        let rel = (choice.gains[i] - own) / own;
        assert!(
            rel.abs() < 0.01,
            "candidate {i}: shared map {} vs own map {own}",
            choice.gains[i]
        );
    }
    let l = lights[choice.index];
    let view = View {
        camera_position_m: c,
        camera_forward: down,
        camera_up: Vec3::Y,
        light: l,
    };
    let mirror = View {
        light: SpotLight::new(
            c * 2.0 - l.position + Vec3::new(0.0, 0.0, 2.0 * (l.position.z - c.z)),
            Vec3::new(-l.direction.x, -l.direction.y, l.direction.z),
            l.half_angle_rad,
            l.c0,
        ),
        ..view
    };
    let chosen = shadowed_fraction(&bvh, &view, k);
    let other = shadowed_fraction(&bvh, &mirror, k);
    eprintln!(
        "camera {:?}: chosen light {:?} (aim {:?}), shadowed {chosen:.4} of the lit view; mirrored {other:.4}",
        c.to_array(),
        l.position.to_array(),
        l.direction.to_array()
    );
    assert!(
        other > 0.01,
        "the mirrored light casts no visible shadow ({other})"
    );
    assert!(chosen < 0.5 * other, "chosen {chosen} vs mirrored {other}");
}

#[test]
fn fused_sigma_is_honest_on_a_noisy_hills_scan() {
    let r = hills();
    let cfg = SimConfig::for_scene("hills").unwrap();
    let scene = builtin("hills").unwrap();
    let areas = scene.surface.mesh.areas_m2();
    let params = QualityParams::new(r.r_min_px_per_m2);
    let nf = areas.len();
    for name in ["fixed_ml", "nbuv_greedy"] {
        let s = r.strategy(name).unwrap();
        let (mut sq, mut sqr, mut sqt) = (vec![0.0; nf], vec![0.0; nf], vec![0.0; nf]);
        let mut ok = vec![true; nf];
        for f in &s.frames {
            let q = ViewQuality::from_frame(&f.face_id, &f.descattered, areas, &params).unwrap();
            let albedo: Vec<f64> = f.albedo.iter().map(|&a| a as f64).collect();
            let truth = face_means(&f.face_id, &f.descattered.valid, &albedo, nf);
            for k in 0..nf {
                let fq = q.faces[k];
                if fq.q <= 0.0 {
                    continue;
                }
                // the penalty for gamma < 1 is a planning device, not a variance
                ok[k] &= fq.gamma >= 1.0;
                sq[k] += fq.q;
                sqr[k] += fq.q * fq.rho_hat;
                sqt[k] += fq.q * truth[k].unwrap();
            }
        }
        let z: Vec<f64> = (0..nf)
            .filter(|&k| ok[k] && sq[k] > 0.0)
            .map(|k| (sqr[k] - sqt[k]) / sq[k] * (r.lambda[k] * sq[k]).sqrt())
            .collect();
        let n = z.len() as f64;
        let mean = z.iter().sum::<f64>() / n;
        let std = (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        eprintln!(
            "{name}: z over {} faces: mean {mean:.3}, std {std:.3}",
            z.len()
        );
        assert!(z.len() > 5000, "only {} faces", z.len());
        assert!((0.8..=1.25).contains(&std), "{name}: std of z = {std}");
        assert!(mean.abs() < 0.1, "{name}: mean of z = {mean}");
    }
    let _ = cfg;
}

#[test]
fn predicted_gain_equals_the_entropy_decrease_of_the_fused_frame() {
    let r = hills();
    let s = r.strategy("nbuv_greedy").unwrap();
    for v in s.views.iter().skip(1) {
        let p = v.predicted_gain.unwrap();
        let rel = (p - v.realised_gain) / v.realised_gain;
        eprintln!(
            "view {}: predicted {p:.1}, realised {:.1} ({:+.2}%)",
            v.index,
            v.realised_gain,
            100.0 * rel
        );
        assert!(
            rel.abs() < 0.05,
            "view {}: predicted {p}, realised {}",
            v.index,
            v.realised_gain
        );
    }
}

// long: one scenario: the predictor against a full render of the same views
#[test]
fn predictor_agrees_with_full_render() {
    let cfg = SimConfig::for_scene("hills").unwrap();
    let scene = builtin("hills").unwrap();
    let bvh = Bvh::new(&scene.surface.mesh);
    let k = cfg.intrinsics();
    let model = ScanModel::new(
        &scene.surface,
        &bvh,
        nbuv::optics::Medium::new(scene.medium.0, scene.medium.1),
        nbuv::optics::Sensor::default(),
        k,
        0.5,
        QualityParams::new(r_min_from_nadir(&k, scene.setup.altitude_m, 0.25)),
    );
    let settings = RenderSettings::default();
    let c = scene.setup.camera_positions_m[1];
    let down = -Vec3::Z;
    // prior state: v(0) from the previous camera position, noise-free
    let v0 = View {
        camera_position_m: scene.setup.camera_positions_m[0],
        camera_forward: down,
        camera_up: Vec3::Y,
        light: cfg.light.at(
            scene.setup.camera_positions_m[0] + Vec3::new(0.12, 0.0, 0.0),
            down,
        ),
    };
    let (_, q0) = frame_quality(&model, &render_view(&model, &v0, &settings), None).unwrap();
    let q_ml: Vec<f64> = q0.q().iter().map(|q| q + Q_PRIOR).collect();
    let lights = [
        cfg.light.at(c + Vec3::new(0.12, 0.0, 0.0), down),
        cfg.light.at(c + Vec3::new(-0.12, 0.0, 0.0), down),
        cfg.light.at(
            c + Vec3::new(0.0, 0.16, 0.0),
            nbuv::plan::candidates::tilted_down(-Vec3::Y, 0.35),
        ),
        cfg.light.at(c + Vec3::new(0.03, 0.0, 0.0), down),
    ];
    let geom = CameraGeometry::compute(
        &model,
        &View {
            camera_position_m: c,
            camera_forward: down,
            camera_up: Vec3::Y,
            light: lights[0],
        }
        .camera(k),
        &cfg.predictor,
    );
    let (mut pred_ig, mut full_ig) = (vec![], vec![]);
    let mut log_ratios = vec![];
    for l in &lights {
        let view = View {
            camera_position_m: c,
            camera_forward: down,
            camera_up: Vec3::Y,
            light: *l,
        };
        let frame = render_view(&model, &view, &settings);
        let (_, q) = frame_quality(&model, &frame, None).unwrap();
        let p = predict_quality(&model, &geom, l, &cfg.predictor);
        let detail = predict_faces(&model, &geom, l, &cfg.predictor);
        pred_ig.push(sparse_gain(&model.lambda, &q_ml, &p));
        full_ig.push(nbuv::estimate::information_gain(
            &model.lambda,
            &q_ml,
            &q.q(),
        ));
        // radiometry per face: predicted against rendered mean pixel variance
        let mut m = vec![0.0; model.faces()];
        let mut px = 0.0;
        for d in &detail {
            m[d.face as usize] = d.mean_pixel_variance;
            px += d.pixels;
        }
        for (f, fq) in q.faces.iter().enumerate() {
            if fq.pixels > 0 && m[f] > 0.0 {
                log_ratios.push((m[f] / fq.mean_pixel_variance).ln().abs());
            }
        }
        // resolution: expected pixels against counted pixel centres
        let counted: f64 = q.faces.iter().map(|f| f.pixels as f64).sum();
        eprintln!("pixels with information: predicted {px:.0}, rendered {counted:.0}");
        assert!(
            (px / counted - 1.0).abs() < 0.03,
            "pixels {px} vs {counted}"
        );
    }
    log_ratios.sort_by(|a, b| a.total_cmp(b));
    let med = log_ratios[log_ratios.len() / 2];
    let p90 = log_ratios[log_ratios.len() * 9 / 10];
    eprintln!(
        "per-face |ln(m_pred / m_render)|: median {med:.3}, p90 {p90:.3} over {} faces",
        log_ratios.len()
    );
    for (p, f) in pred_ig.iter().zip(&full_ig) {
        eprintln!(
            "IG predicted {p:.1}, from the rendered frame {f:.1} ({:+.2}%)",
            100.0 * (p / f - 1.0)
        );
    }
    for (p, f) in pred_ig.iter().zip(&full_ig) {
        assert!((p / f - 1.0).abs() < 0.08, "predicted {p} vs rendered {f}");
    }
    assert!(med < 0.1 && p90 < 0.3, "median {med}, p90 {p90}");
    // the same ranking of the lights
    let rank = |v: &[f64]| {
        let mut i: Vec<usize> = (0..v.len()).collect();
        i.sort_by(|&a, &b| v[b].total_cmp(&v[a]));
        i
    };
    assert_eq!(rank(&pred_ig), rank(&full_ig));
}

#[test]
fn simulate_cli_prints_the_table_and_writes_json_and_plots() {
    let dir = tempdir();
    let json = dir.path().join("sim.json");
    let out = dir.path().join("plots");
    let o = nbuv(
        dir.path(),
        &[
            "simulate",
            "--scene",
            "tank",
            "--views",
            "3",
            "--width",
            "80",
            "--json",
            json.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for name in ["fixed_average", "fixed_ml", "nbuv_greedy"] {
        assert!(stdout.contains(name), "{stdout}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for name in ["fixed_average", "fixed_ml", "nbuv_greedy"] {
        for key in ["total_uncertainty", "entropy", "albedo_rmse"] {
            let x = v["strategies"][name][key].as_f64().unwrap_or(f64::NAN);
            assert!(x.is_finite(), "{name}.{key} = {x}");
        }
    }
    let views = v["views"].as_array().unwrap();
    assert_eq!(views.len(), 3);
    assert!(views[1]["predicted_gain"].as_f64().unwrap() > 0.0);
    assert_eq!(views[1]["candidates"].as_u64(), Some(40));
    for f in ["positions.png", "sigma.png"] {
        let img = nbuv::io::read_png(out.join(f)).unwrap();
        assert!(img.width > 100 && img.height > 100);
    }
    // bad input is a clear error
    let o = nbuv(dir.path(), &["simulate", "--scene", "reef"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown scene"));
}

#[test]
fn cube_path_optimisation_lowers_total_uncertainty_by_30_percent() {
    let mut cfg = SimConfig::for_scene("cube").unwrap();
    cfg.greedy = false;
    let r = simulate(&cfg).unwrap();
    let trivial = r.strategy("fixed_ml").unwrap();
    let opt = r.strategy("path_optimised").unwrap();
    let drop = 1.0 - opt.total_uncertainty / trivial.total_uncertainty;
    // also over the faces the trivial path itself saw (how much is coverage)
    let seen: Vec<usize> = (0..r.lambda.len())
        .filter(|&k| trivial.q_sum[k] > 0.0)
        .collect();
    let u_on = |s: &nbuv::plan::StrategyResult| {
        seen.iter().map(|&k| r.lambda[k] * s.sigma[k]).sum::<f64>()
    };
    eprintln!(
        "cube U: trivial {:.1}, optimised {:.1} ({:.1}% lower); over the trivial path's faces {:.1} vs {:.1}; planning {:.1} s",
        trivial.total_uncertainty,
        opt.total_uncertainty,
        100.0 * drop,
        u_on(trivial),
        u_on(opt),
        r.planning_seconds
    );
    assert!(drop >= 0.30, "U lowered by only {:.1}%", 100.0 * drop);
    assert!(opt.entropy < trivial.entropy);
    // every optimised view stayed inside its bounds: altitude within 0.6-1.2 x 0.84 m
    for v in &opt.views {
        assert!(
            v.camera_position_m[2] >= 0.6 * 0.84 - 1e-9
                && v.camera_position_m[2] <= 1.2 * 0.84 + 1e-9
        );
    }
}
