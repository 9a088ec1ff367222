//! Planning benchmarks (issue 4): one greedy decision and the cube path
//! optimisation, set up as `nbuv simulate` / `nbuv scan` run them.
//!
//! The fused state every benchmark plans from is the one the scan has at
//! that point: the view v(0) rendered by the full renderer (fast settings),
//! exposed with sensor noise (seed 1, as `nbuv simulate`), descattered and
//! fused with ML over the prior. Its set-up is not timed.
//!
//! - `greedy_tank_40_640x480`: the camera at the tank path's second
//!   position, 0.20 m above the relief, facing down, 640 x 480, 60 degree
//!   field of view; the rig's 40 candidates (radii 2-10 cm, facing down,
//!   30 degree cone, c0 5000). Timed: `CameraGeometry::compute` +
//!   `choose_light`.
//! - `greedy_hills_288`: `SimConfig::for_scene("hills")` (160 x 120), the
//!   camera at the second position (over the first hill), the paper's 288
//!   candidates. Timed: `CameraGeometry::compute` + `choose_light`.
//! - `path_cube`: `optimise_path` with the settings of
//!   `SimConfig::for_scene("cube")` from the trivial path (the 5 views after
//!   v(0), fixed 0.34 m baseline, light aimed at the view centre).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use nbuv::estimate::{FaceFusion, QualityParams};
use nbuv::geometry::{Bvh, Intrinsics, Ray, SpotLight};
use nbuv::math::Vec3;
use nbuv::optics::{Medium, Sensor};
use nbuv::plan::candidates::{paper_288, rig_40, LightTemplate, TravelEnvelope};
use nbuv::plan::frames::{frame_quality, render_view};
use nbuv::plan::model::{r_min_from_nadir, ScatteringGains};
use nbuv::plan::path::optimise_path;
use nbuv::plan::simulate::CandidateSet;
use nbuv::plan::{choose_light, CameraGeometry, ScanModel, SimConfig, View};
use nbuv::scenes::{builtin, BuiltinScene, LightAim};

/// The light of a fixed-baseline view (as `nbuv simulate` places it).
fn fixed_light(bvh: &Bvh, c: Vec3, offset: Vec3, aim: LightAim, t: LightTemplate) -> SpotLight {
    let pos = c + offset;
    match aim {
        LightAim::StraightDown => t.at(pos, -Vec3::Z),
        LightAim::AtViewCentre => {
            let target = bvh
                .cast(&Ray::new(c, -Vec3::Z), f64::INFINITY)
                .map_or(Vec3::new(c.x, c.y, 0.0), |h| c - Vec3::Z * h.t);
            t.at(pos, target - pos)
        }
    }
}

struct Setup {
    scene: BuiltinScene,
    bvh: Bvh,
    cfg: SimConfig,
}

impl Setup {
    fn new(name: &str, width: u32, height: u32) -> Setup {
        let scene = builtin(name).expect("built-in scene");
        let bvh = Bvh::new(&scene.surface.mesh);
        let mut cfg = SimConfig::for_scene(name).expect("scene config");
        cfg.width = width;
        cfg.height = height;
        Setup { scene, bvh, cfg }
    }

    fn model(&self) -> ScanModel<'_> {
        let k: Intrinsics = self.cfg.intrinsics();
        let r_min = r_min_from_nadir(&k, self.scene.setup.altitude_m, self.cfg.r_min_fraction);
        ScanModel::new(
            &self.scene.surface,
            &self.bvh,
            Medium::new(self.scene.medium.0, self.scene.medium.1),
            Sensor::default(),
            k,
            self.cfg.rho_bar,
            QualityParams::new(r_min),
        )
    }

    /// q_ML (prior included) after the noisy v(0) frame is fused.
    fn q_after_v0(&self, model: &ScanModel) -> Vec<f64> {
        let s = &self.scene.setup;
        let c = s.camera_positions_m[0];
        let v0 = View {
            camera_position_m: c,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light: fixed_light(
                &self.bvh,
                c,
                s.initial_baseline_m,
                s.light_aim,
                self.cfg.light,
            ),
        };
        let frame = render_view(model, &v0, &self.cfg.render);
        let x = frame.expose(&model.sensor, self.cfg.seed.wrapping_mul(1000));
        let (_, q) = frame_quality(model, &frame, Some(&x)).expect("v(0) quality");
        let mut fusion = FaceFusion::new(model.lambda.clone());
        fusion.add_view(&q).expect("fuse v(0)");
        fusion.q_ml()
    }

    fn candidates(&self, c: Vec3) -> Vec<SpotLight> {
        let env = TravelEnvelope::unbounded();
        match self.cfg.candidates {
            CandidateSet::Paper288(r) => paper_288(c, r, self.cfg.light, &env),
            CandidateSet::Rig40(r) => rig_40(c, r, self.cfg.light, &env),
        }
    }
}

/// The gains the predictor takes for the multiple-scattering model, as
/// measured on the tank's path-traced scan (docs/physics.md).
const TANK_MULTIPLE: ScatteringGains = ScatteringGains {
    ambient: 1.7,
    backscatter: 3.5,
    blur: 1.15,
    model_rel_error: 0.08,
    max_model_sigma: 0.25,
};

fn greedy(
    c: &mut Criterion,
    bench: &str,
    scene: &str,
    (width, height): (u32, u32),
    n: usize,
    scattering: ScatteringGains,
) {
    let setup = Setup::new(scene, width, height);
    let model = setup.model().with_scattering(scattering);
    let q_ml = setup.q_after_v0(&model);
    let cam_pos = setup.scene.setup.camera_positions_m[1];
    let lights = setup.candidates(cam_pos);
    assert_eq!(lights.len(), n);
    let camera = View {
        camera_position_m: cam_pos,
        camera_forward: -Vec3::Z,
        camera_up: Vec3::Y,
        light: lights[0],
    }
    .camera(model.intrinsics);
    let p = setup.cfg.predictor;
    let mut group = c.benchmark_group("plan");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(if n > 100 { 15 } else { 5 }));
    group.bench_function(bench, |b| {
        b.iter(|| {
            let geom = CameraGeometry::compute(&model, &camera, &p);
            choose_light(&model, &geom, &lights, &q_ml, &p)
                .expect("a choice")
                .index
        })
    });
    group.finish();
}

fn greedy_tank_40(c: &mut Criterion) {
    let single = ScatteringGains::SINGLE;
    greedy(c, "greedy_tank_40_640x480", "tank", (640, 480), 40, single);
    let name = "greedy_tank_40_640x480_multiple";
    greedy(c, name, "tank", (640, 480), 40, TANK_MULTIPLE);
}

fn greedy_hills_288(c: &mut Criterion) {
    let single = ScatteringGains::SINGLE;
    greedy(c, "greedy_hills_288", "hills", (160, 120), 288, single);
}

fn path_cube(c: &mut Criterion) {
    let setup = Setup::new("cube", 160, 120);
    let model = setup.model();
    let q_start = setup.q_after_v0(&model);
    let s = &setup.scene.setup;
    let ps = setup.cfg.path.expect("the cube runs the path optimisation");
    let trivial: Vec<View> = s.camera_positions_m[..s.view_count]
        .iter()
        .skip(1)
        .map(|&cp| View {
            camera_position_m: cp,
            camera_forward: -Vec3::Z,
            camera_up: Vec3::Y,
            light: fixed_light(
                &setup.bvh,
                cp,
                s.fixed_baseline_m,
                s.light_aim,
                setup.cfg.light,
            ),
        })
        .collect();
    let env = TravelEnvelope::unbounded();
    let mut group = c.benchmark_group("plan");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(15));
    group.bench_function("path_cube", |b| {
        b.iter(|| {
            let r = optimise_path(
                &model,
                &trivial,
                &q_start,
                setup.cfg.light,
                &env,
                &ps,
                &setup.cfg.predictor,
                None,
            );
            r.evaluations
        })
    });
    group.finish();
}

criterion_group!(benches, greedy_tank_40, greedy_hills_288, path_cube);
criterion_main!(benches);
